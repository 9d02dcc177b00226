"""The drives' supervision of their master: SYNC loss (CiA 301 SYNC consumer, 0x1006) and
RPDOs of the wrong length.

The heartbeat consumer (0x1016) lives with the node (:meth:`drives.node.DriveNode.
check_heartbeats`); this module watches the SYNC. Like CANopenNode's SYNC consumer, a node
that has received a SYNC in OPERATIONAL expects the next one within 1.5 × the communication
cycle period 0x1006; when it does not come, the node signals EMCY 0x8100 (communication) and
takes the CiA 402 fault reaction (0x605E: quick-stop ramp, then FAULT, brake closed). The
watch re-arms with the next SYNC, so one loss gives one EMCY.

All times are the drive system's clock (s): the virtual clock in lock-step runs, the
wall-clock-paced clock in `vrc drives`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from vrc.drives.cia402 import EmcyCode, ErrorRegister, NmtState

if TYPE_CHECKING:
    from vrc.drives.node import DriveNode
    from vrc.drives.pdo import Pdo

#: a SYNC is overdue after this many communication cycle periods (CANopenNode uses 1.5)
SYNC_TIMEOUT_FACTOR = 1.5


class SyncWatch:
    """Last SYNC time per node; :meth:`check` faults the nodes whose SYNC is overdue."""

    def __init__(self, factor: float = SYNC_TIMEOUT_FACTOR) -> None:
        self._last: dict[int, float] = {}
        #: a SYNC is overdue after ``factor`` × 0x1006 (raise it for masters on busy hosts)
        self.factor = factor

    def seen(self, nodes: Sequence[DriveNode], now: float) -> None:
        """A SYNC arrived at ``now`` s: (re-)arm every node that is OPERATIONAL."""
        last = self._last
        for node in nodes:
            if node.nmt_state is NmtState.OPERATIONAL:
                last[node.node_id] = now

    def seen_all(self, node_ids: Sequence[int], now: float) -> None:
        """:meth:`seen` when every node is known to be OPERATIONAL (the direct exchange)."""
        self._last.update(dict.fromkeys(node_ids, now))

    def check(self, nodes: Sequence[DriveNode], now: float) -> None:
        """Fault every armed, OPERATIONAL node whose SYNC is overdue at ``now`` s."""
        last = self._last
        if not last:
            return
        for node in nodes:
            t = last.get(node.node_id)
            if t is None:
                continue
            period_us = node.values[(0x1006, 0)]
            if not period_us or node.nmt_state is not NmtState.OPERATIONAL or not node.alive:
                del last[node.node_id]  # not a SYNC consumer (any more): disarm
                continue
            timeout = self.factor * period_us * 1e-6
            if now - t > timeout + 1e-12:
                del last[node.node_id]  # one EMCY per loss; the next SYNC re-arms
                node.fault(EmcyCode.SYNC_LOST,
                           f"no SYNC for {1e3 * (now - t):.1f} ms (0x1006 = {period_us} µs)")


def rpdo_length_error(node: DriveNode, pdo: Pdo, n_bytes: int) -> bool:
    """An RPDO frame of ``n_bytes`` for ``pdo`` whose mapping has another length (CiA 301,
    as CANopenNode does it): shorter → EMCY 0x8210 and the frame is dropped (returns True);
    longer → EMCY 0x8220 and the mapped bytes are used (returns False). One EMCY per kind
    while the error lasts (not one per frame): it is re-armed by a frame of the right
    length."""
    short = n_bytes < pdo.length
    code = EmcyCode.PDO_LENGTH if short else EmcyCode.PDO_LENGTH_EXCEEDED
    flags = node.rpdo_length_errors
    if pdo.number not in flags or flags[pdo.number] != code:
        flags[pdo.number] = code
        node.send_emcy(int(code), int(ErrorRegister.GENERIC | ErrorRegister.COMMUNICATION))
    return short


def rpdo_length_ok(node: DriveNode, pdo: Pdo) -> None:
    """A frame of the right length arrived: the next length error signals again."""
    node.rpdo_length_errors.pop(pdo.number, None)
