"""Supervision of the drives by the master: heartbeat consumer, EMCY records, lost TPDOs.

Everything runs on the virtual clock (``now`` in s) passed in by the cycle; nothing here reads the
wall clock, so lock-step runs stay deterministic.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import Enum

_EMCY = struct.Struct("<HB5s")


class FaultKind(Enum):
    """Why the master stopped the motion."""

    EMCY = "emergency message"
    HEARTBEAT_LOST = "heartbeat lost"
    TPDO_LOST = "TPDO missing"
    DRIVE_FAULT = "drive in FAULT state"
    NMT_STATE = "node left OPERATIONAL"
    EMERGENCY_STOP = "emergency stop"


@dataclass(frozen=True)
class Fault:
    """One detected fault: which node, what, when (virtual time, s) and the EMCY code if any."""

    kind: FaultKind
    node: int
    time: float
    code: int = 0
    register: int = 0
    detail: str = ""

    def describe(self) -> str:
        """One line, e.g. ``drive 3: emergency message 0x8611 (following error) at 1.204 s``."""
        code = f" 0x{self.code:04X}" if self.kind is FaultKind.EMCY else ""
        detail = f" ({self.detail})" if self.detail else ""
        return f"drive {self.node}: {self.kind.value}{code}{detail} at {self.time:.3f} s"


def decode_emcy(data: bytes) -> tuple[int, int, bytes]:
    """(error code U16, error register U8, 5 manufacturer bytes) of an EMCY frame's data."""
    return _EMCY.unpack(bytes(data).ljust(8, b"\0")[:8])


class HeartbeatConsumer:
    """Tracks the last heartbeat of each node; a node silent for longer than ``consumer_time`` s
    (CiA 301 0x1016) has expired. Monitoring of a node starts with its first heartbeat."""

    def __init__(self, node_ids: tuple[int, ...], consumer_time: float) -> None:
        self.consumer_time = float(consumer_time)
        self._last: dict[int, float | None] = dict.fromkeys(node_ids)
        self._oldest = math.inf  # s, the oldest last heartbeat of a monitored node
        self.states: dict[int, int] = {}

    def beat(self, node: int, state: int, now: float) -> None:
        """Record a heartbeat (NMT state byte ``state``) of ``node`` at time ``now`` s."""
        if node in self._last:
            self._last[node] = now
            self.states[node] = state
            self._oldest = min((t for t in self._last.values() if t is not None),
                               default=math.inf)

    def beat_many(self, beats: list, state: int) -> None:
        """:meth:`beat` for each (node, time s) of ``beats``, in order (one state byte)."""
        last = self._last
        for node, now in beats:
            if node in last:
                last[node] = now
                self.states[node] = state
        self._oldest = min((t for t in last.values() if t is not None), default=math.inf)

    def last_seen(self) -> list[float]:
        """Each monitored node's last heartbeat time s, in node order (NaN: none yet)."""
        return [math.nan if t is None else t for t in self._last.values()]

    def last(self, node: int) -> float | None:
        """Time in s of ``node``'s last heartbeat (None before the first)."""
        return self._last.get(node)

    def expired(self, now: float) -> list[int]:
        """The monitored nodes whose heartbeat is overdue at ``now`` s, in node order."""
        limit = self.consumer_time
        if now - self._oldest <= limit:  # (the oldest heartbeat is recent: none is overdue)
            return []
        return [n for n, t in self._last.items() if t is not None and now - t > limit]
