"""N emulated drives + the plant on one bus: frame dispatch, SYNC processing, time advance,
supervision, true-state read-out and fault injection (API.md)."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import repeat
from operator import le, setitem

import can
import numpy as np
from vrc.drives import kernel
from vrc.drives.axis import AxisParams, Scaling
from vrc.drives.bus import LockstepBus, LockstepFrame, accounting_state, set_accounting_state
from vrc.drives.cia402 import (
    COB_NMT,
    COB_SYNC,
    PDO_NOT_VALID,
    EmcyCode,
    NmtState,
    State402,
    cob_heartbeat,
    cob_sdo_rx,
    cob_sdo_tx,
)
from vrc.drives.errors import ConfigurationError
from vrc.drives.motor import OFF, RUN_CSP, STOP, ServoLoops
from vrc.drives.node import (
    _STATE_BITS,
    _SUPPORTED,
    _SW_FOLLOWING_ERROR,
    _SW_FOLLOWS,
    _SW_INTERNAL_LIMIT,
    _SW_REMOTE,
    _SW_TARGET_REACHED,
    _TARGET_WINDOW,
    DriveNode,
)
from vrc.drives.pdo import Pdo
from vrc.drives.plan import BlockPlan, plan_cycles
from vrc.drives.plant import ArmDynamics, Plant
from vrc.drives.supervision import SyncWatch, rpdo_length_error, rpdo_length_ok
from vrc.drives.timing import FrameSpec

_OP = NmtState.OPERATIONAL
_SYNC_COB = (0x1005, 0)  # COB-ID SYNC
_RPDO_COMM_IDS = tuple((0x1400 + k, 1) for k in range(4))  # the RPDOs' COB-ID entries
_EXTENDED = 1 << 29  # a PDO COB-ID's frame bit: 29-bit identifier
_OE, _QSA = State402.OPERATION_ENABLED, State402.QUICK_STOP_ACTIVE
_SW_BASE = {state: bits | _SW_REMOTE for state, bits in _STATE_BITS.items()}
# the computed objects a TPDO may map, as column codes of DriveSystem._columns
_COLUMN = {(0x6041, 0): 0, (0x6064, 0): 1, (0x606C, 0): 2, (0x6077, 0): 3, (0x6074, 0): 4,
           (0x6062, 0): 5, (0x60F4, 0): 6, (0x6063, 0): 7}
_C_SW, _C_POS, _C_VEL, _C_TQ, _C_TQ_DEM, _C_DEM, _C_FE, _C_POS_DEM = range(8)


_VEL, _TQ, _TQ_DEM, _DEM, _FE = (0x606C, 0), (0x6077, 0), (0x6074, 0), (0x6062, 0), (0x60F4, 0)
_SW, _POS, _POS_DEM = (0x6041, 0), (0x6064, 0), (0x6063, 0)
_I32_MAX, _I32_MIN = 2**31 - 1, -(2**31)
# the block path (DriveSystem.run_steady): RPDO objects → kernel.RX_* row (None: the controlword,
# which leaves the state machine as it is), TPDO columns → kernel.TX_* row
_STEADY_KEYS = {(0x6040, 0): None, (0x607A, 0): kernel.RX_TARGET, (0x60B2, 0): kernel.RX_TQ_OFF,
                (0x60B1, 0): kernel.RX_V_OFF, (0x6071, 0): kernel.RX_T_TARGET}
_STEADY_COLUMNS = {_C_SW: kernel.TX_SW, _C_POS: kernel.TX_POS, _C_VEL: kernel.TX_VEL,
                   _C_TQ: kernel.TX_TQ}
_CW, _TARGET, _PERIOD = (0x6040, 0), (0x607A, 0), (0x1006, 0)
# the RPDO rows that tell the kernel an object is mapped (cfg flags)
_RX_FLAGS = {kernel.RX_TQ_OFF: kernel.CFG_TQ_OFF, kernel.RX_V_OFF: kernel.CFG_V_OFF,
             kernel.RX_T_TARGET: kernel.CFG_T_TARGET}
# the kernel's ``ax`` rows read from the nodes' objects: configuration, stored set-points
_AX_STATIC = ((kernel.AX_OFFSET, (0x60B0, 0)), (kernel.AX_LO, (0x607D, 1)),
              (kernel.AX_HI, (0x607D, 2)), (kernel.AX_TW, _TARGET_WINDOW))
_AX_STORED = ((kernel.AX_TARGET, _TARGET), (kernel.AX_TQ_OFF, (0x60B2, 0)),
              (kernel.AX_V_OFF, (0x60B1, 0)), (kernel.AX_T_TARGET, (0x6071, 0)))
# the set-point rows a block hands back to the loops
_SP_BACK = [kernel.SP_NAMES.index(name) for name in ("p_prev", "t_off", "v_off", "t_target")]
STOP_TIMEOUT_S = 0.5  # a quick stop / fault reaction closes the brake after this at the latest


@dataclass(frozen=True)
class PlantState:
    """The true state at time ``t`` [s]: joint ``q`` [rad], ``qd`` [rad/s], applied joint torque
    ``tau_joint`` [N·m] (all (n,)), each drive's power state and brake."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    tau_joint: np.ndarray
    states: tuple[State402, ...]
    brakes: tuple[bool, ...]


class DriveSystem:
    """The drives of one arm and the arm itself, attached to ``bus``.

    ``params``: one :class:`AxisParams` per joint; ``dynamics``: the true arm
    (:class:`~drives.plant.ArmDynamics`); ``q0`` (n,) initial joint rad; ``node_ids`` default
    1..n; ``inner_rate_hz``: drive loops and plant integration; ``can_fd``: FD PDOs;
    ``auto_advance``: on every SYNC first advance by the interpolation period (threaded buses);
    ``compiled``: run the inner loops and the plant in compiled code where they can (default:
    when numba is installed; False = the pure-Python reference throughout).
    """

    def __init__(
        self,
        bus: can.BusABC,
        params: Sequence[AxisParams],
        dynamics: ArmDynamics,
        q0: Sequence[float] | np.ndarray,
        node_ids: Iterable[int] | None = None,
        inner_rate_hz: float = 4000.0,
        can_fd: bool = False,
        auto_advance: bool = False,
        qd0: np.ndarray | None = None,
        compiled: bool | None = None,
    ) -> None:
        params = list(params)
        if not params:
            raise ConfigurationError("a drive system needs at least one axis")
        if inner_rate_hz <= 0:
            raise ConfigurationError(f"inner_rate_hz must be positive, got {inner_rate_hz}")
        ids = list(node_ids) if node_ids is not None else list(range(1, len(params) + 1))
        if len(ids) != len(params) or len(set(ids)) != len(ids):
            raise ConfigurationError(f"need {len(params)} distinct node ids, got {ids}")
        self.bus = bus
        self.h = 1.0 / inner_rate_hz
        self.params = tuple(params)
        self.scaling = Scaling(params)
        self.loops = ServoLoops(params, self.h)
        self.plant = Plant(dynamics, np.asarray(q0, dtype=float), self.h, qd0)
        if self.plant.n != len(params):
            raise ConfigurationError(f"q0 has {self.plant.n} joints, params {len(params)}")
        self.auto_advance = auto_advance
        self.compiled = kernel.AVAILABLE if compiled is None else bool(compiled) and \
            kernel.AVAILABLE
        if self.compiled:
            kernel.warm_up()
        self.time = 0.0
        self._steps = 0
        self.tau_joint = np.zeros(len(params))
        self._ready = False
        self._dispatch: dict[int, list] = {}
        self._event_tpdos = False
        self._notifier: can.Notifier | None = None
        self._lockstep = isinstance(bus, LockstepBus)
        # The dispatch table and the direct-exchange links below are derived from the nodes'
        # PDOs, heartbeat consumers and SYNC COB-IDs. A change only marks them stale
        # (rebuild_dispatch); they are derived again before the next use (_fresh): the SDO
        # configuration at start-up changes them about 40 times between two uses.
        self._stale = False
        self._direct_version = 0
        self._direct_static = False
        self._direct_rpdos: dict[int, tuple] = {}
        self._direct_tpdos: list = []
        self._direct_rx: list = []
        self._needed: frozenset = frozenset()
        self._rated: list = []
        self._permille = np.zeros(0)
        self._needed_direct: frozenset = frozenset()
        self._direct_plans: list = []
        self._direct_zip: tuple | None = None
        self._valid_rpdos: list = []
        self._steady: _SteadyStatics | None = None
        #: counts the nodes' object writes that have side effects (DriveNode._after_write):
        #: the block path's cached configuration is derived again when it changes
        self.objects_version = 0
        self.sync_watch = SyncWatch()  # SYNC-loss supervision of the master
        self.nodes = [
            DriveNode(self, i, nid, p, can_fd)
            for i, (nid, p) in enumerate(zip(ids, params, strict=True))
        ]
        self._by_id = {node.node_id: node for node in self.nodes}
        self._sdo_handlers = {cob_sdo_rx(node.node_id): self._sdo_handler(node)
                              for node in self.nodes}
        self._node_ids = [node.node_id for node in self.nodes]
        self._silent_boot = True
        for node in self.nodes:
            node.reset_application()
        self._silent_boot = False
        self._ready = True
        lp = self.loops
        for i, qi in enumerate(self.plant.q.tolist()):
            lp.enc[i] = lp.p_dem[i] = round(qi * lp.kc[i])
        self._rebuild()
        self.hub = bus.hub if isinstance(bus, LockstepBus) else None
        if isinstance(bus, LockstepBus):
            bus.set_receive_callback(self.on_message)

    # ------------------------------------------------------------------ wiring
    def power_on(self) -> None:
        """Every node sends its boot-up frame and enters PRE-OPERATIONAL."""
        for node in self.nodes:
            node.boot()

    def start(self) -> None:
        """Threaded buses (virtual, socketcan): receive in a python-can Notifier thread."""
        if self._notifier is None:
            self._notifier = can.Notifier(self.bus, [self.on_message], timeout=0.05)

    def stop(self) -> None:
        """Stop the Notifier thread started by :meth:`start`."""
        if self._notifier is not None:
            self._notifier.stop()
            self._notifier = None

    def node(self, node_id: int) -> DriveNode:
        """The drive with ``node_id``."""
        try:
            return self._by_id[node_id]
        except KeyError:
            raise ConfigurationError(f"no drive with node id {node_id}") from None

    def rebuild_dispatch(self) -> None:
        """The COB-ID → handler table and the direct-exchange links are to be derived again
        (after PDO or heartbeat-consumer changes), before their next use (:meth:`_fresh`)."""
        if self._ready:
            self._stale = True

    def _fresh(self) -> None:
        """Derive the dispatch table and the links again if a change made them stale (every
        entry point that uses them calls this first; the hot ones test ``_stale`` inline)."""
        if self._stale:
            self._stale = False
            self._rebuild()

    def _sdo_alone(self, cob: int) -> bool:
        """Only its node's SDO server would handle a frame on the SDO COB-ID ``cob`` in the
        table derived now: no SYNC COB-ID and no valid RPDO of any node is ``cob`` (read from
        the objects, as compiling them would give it: the PDOs stay uncompiled meanwhile)."""
        for node in self.nodes:
            v = node.values
            if v[_SYNC_COB] & 0x7FF == cob:
                return False
            for key in _RPDO_COMM_IDS:
                raw = v[key]
                if not raw & PDO_NOT_VALID and raw & (
                        0x1FFFFFFF if raw & _EXTENDED else 0x7FF) == cob:
                    return False
        return True

    @property
    def direct_version(self) -> int:
        """Changes with every derivation of the links (a master re-checks its layouts then)."""
        if self._stale:
            self._fresh()
        return self._direct_version

    @property
    def direct_static(self) -> bool:
        """The links the direct exchange relies on hold (see :meth:`_link_direct`)."""
        self._fresh()
        return self._direct_static

    @property
    def direct_rpdos(self) -> dict[int, tuple]:
        """RPDO COB-ID → ((node, pdo), ...) the direct exchange feeds (:meth:`_link_direct`)."""
        self._fresh()
        return self._direct_rpdos

    def _rebuild(self) -> None:
        """Derive the COB-ID → handler table and the direct-exchange links."""
        table: dict[int, list] = {COB_NMT: [self._on_nmt]}
        event = False
        for node in self.nodes:
            table.setdefault(cob_sdo_rx(node.node_id), []).append(
                self._sdo_handlers[cob_sdo_rx(node.node_id)])
            table.setdefault(node.values[(0x1005, 0)] & 0x7FF, []).append(None)
            for pdo in node.rpdos:
                if pdo.valid:
                    table.setdefault(pdo.cob_id, []).append(self._rpdo_handler(node, pdo))
            for entry in node.consumers:
                table.setdefault(cob_heartbeat(entry[0]), []).append(self._hb_handler(node))
            event |= any(p.valid and p.trans_type >= 254 for p in node.tpdos)
        for cob, handlers in table.items():
            if None in handlers:  # a SYNC COB-ID: one handler for all nodes
                table[cob] = [self._on_sync] + [h for h in handlers if h is not None]
        self._dispatch = table
        self._event_tpdos = event
        self._link_direct(table)

    def _link_direct(self, table: dict[int, list]) -> None:
        """What the direct exchange (:meth:`direct_sync`, :meth:`direct_rpdo`) may rely on
        until the next :meth:`rebuild_dispatch`: the SYNC reaches only :meth:`_on_sync`, every
        valid TPDO is synchronous on every SYNC, every valid RPDO's COB-ID reaches RPDO
        handlers only. ``direct_version`` changes with every rebuild (a master re-checks its
        layouts then)."""
        self._direct_version += 1
        self._direct_tpdos = [(node, pdo) for node in self.nodes for pdo in node.tpdos
                              if pdo.valid]
        rpdos: dict[int, list] = {}
        for node in self.nodes:
            for pdo in node.rpdos:
                if pdo.valid:
                    rpdos.setdefault(pdo.cob_id, []).append((node, pdo))
        self._direct_rpdos = {cob: tuple(targets) for cob, targets in rpdos.items()
                             if len(table.get(cob, ())) == len(targets) and not any(
                                 p.extended or not p.synchronous for _, p in targets)}
        self._direct_rx = [pdo for targets in self._direct_rpdos.values() for _, pdo in targets]
        self._needed = frozenset(_COLUMN[k] for node in self.nodes for k in node.tpdo_needs
                                 if k in _COLUMN)
        plans = [tuple(_COLUMN.get(k) for k in pdo.keys) for _, pdo in self._direct_tpdos]
        self._direct_plans = plans
        self._needed_direct = frozenset(c for plan in plans for c in plan if c is not None)
        # one TPDO per node, all alike, computed objects only: the answer is one zip
        alike = len(plans) == len(self.nodes) and len(set(plans)) == 1 and None not in plans[0] \
            and [node for node, _ in self._direct_tpdos] == self.nodes
        self._direct_zip = plans[0] if alike else None
        # the valid RPDOs, the only ones a frame can leave pending (SYNC path)
        self._valid_rpdos = [(node, pdo) for node in self.nodes for pdo in node.rpdos
                             if pdo.valid]
        self._direct_static = (
            table.get(COB_SYNC) == [self._on_sync]
            and all(node.values[(0x1005, 0)] & 0x7FF == COB_SYNC for node in self.nodes)
            and all(p.trans_type == 1 and not p.extended for _, p in self._direct_tpdos)
            and not self._event_tpdos
        )

    def on_message(self, msg: can.Message) -> None:
        """Handle one received frame (the lock-step callback or the Notifier listener)."""
        if msg.is_error_frame or msg.is_remote_frame:
            return
        if self._stale:  # an SDO request changes nothing its own handling needs: no rebuild
            sdo = self._sdo_handlers.get(msg.arbitration_id)
            if sdo is not None and self._sdo_alone(msg.arbitration_id):
                sdo(msg)
                return
            self._fresh()
        handlers = self._dispatch.get(msg.arbitration_id)
        if handlers is not None:
            for handler in handlers:
                handler(msg)

    def send(self, cob_id: int, data: bytes, node: DriveNode, fd: bool = False) -> None:
        """Transmit a frame on behalf of ``node`` (nothing if the node is dead)."""
        if not node.alive or self._silent_boot:
            return
        if self._lockstep:  # no python-can Message unless someone looks (drives/bus.py)
            self.bus.send_frame(cob_id, data, fd)
            return
        self.bus.send(
            can.Message(
                arbitration_id=cob_id,
                data=data,
                is_extended_id=cob_id > 0x7FF,
                is_fd=fd,
                bitrate_switch=fd,
                timestamp=self.time,
                check=False,
            )
        )

    # ------------------------------------------------------------------ handlers
    def _on_nmt(self, msg: can.Message) -> None:
        if len(msg.data) < 2:
            return
        command, target = msg.data[0], msg.data[1]
        for node in self.nodes:
            if node.alive and target in (0, node.node_id):
                node.nmt(command)

    def _sdo_handler(self, node: DriveNode):
        tx = cob_sdo_tx(node.node_id)

        def handle(msg: can.Message) -> None:
            if not node.alive or node.nmt_state not in (NmtState.PRE_OPERATIONAL, _OP):
                return
            response = node.sdo.handle(msg.data)
            if response is not None:
                self.send(tx, response, node)

        return handle

    def _rpdo_handler(self, node: DriveNode, pdo: Pdo):
        def handle(msg: can.Message) -> None:
            if not node.alive or node.nmt_state is not _OP:
                return
            size = len(msg.data)
            if size != pdo.packer.size:  # (pdo.length, without the property call)
                if rpdo_length_error(node, pdo, size):
                    return
            elif node.rpdo_length_errors:
                rpdo_length_ok(node, pdo)
            values = pdo.packer.unpack_from(msg.data)
            if pdo.synchronous:
                pdo.pending = values
            else:
                self._apply_rpdo(node, pdo, values)

        return handle

    def _hb_handler(self, node: DriveNode):
        def handle(msg: can.Message) -> None:
            node.heartbeat_seen(msg.arbitration_id - 0x700, self.time)

        return handle

    @staticmethod
    def _apply_rpdo(node: DriveNode, pdo: Pdo, values: tuple) -> None:
        store = node.values
        after = node._after_write
        for key, value in zip(pdo.keys, values, strict=True):
            index = key[0]
            if index == 0x607A:  # every cycle in CSP: a new interpolation interval
                store[key] = value
                node.new_position_target()
                continue
            if index == 0x6040:  # every cycle: the state machine (memoized when unchanged)
                store[key] = value
                memo = node._cw_memo  # (apply_controlword's own memo test, without the call)
                if memo is None or memo[1] != value or memo[0] is not node.state \
                        or memo[2] != node.prev_cw:
                    node.apply_controlword(value)
                continue
            if key == (0x6060, 0) and value not in _SUPPORTED:
                continue
            if store[key] == value:
                continue  # unchanged set-point: no side effect needed
            store[key] = value
            # every cycle in CST and with feed-forward: DriveNode._after_write's lines for them
            # (without its count of configuration changes, objects_version)
            if index == 0x6071:
                node.loops.t_target[node.i] = value * node.rated / 1000.0
                continue
            if index == 0x60B2:
                node.loops.t_off[node.i] = value * node.rated / 1000.0
                continue
            if index == 0x60B1:
                node.loops.v_off[node.i] = value * node.loops.cm[node.i]
                continue
            after(index, key[1])

    # ------------------------------------------------------------------ direct exchange
    def direct_ready(self) -> bool:
        """The next SYNC and RPDOs may be exchanged directly (:meth:`direct_sync`): the links
        of :meth:`_link_direct` hold, every node is alive and OPERATIONAL, no TPDO is to be
        lost (fault injection), no RPDO length error is pending, no auto-advance."""
        if self._stale:
            self._fresh()
        if not self._direct_static or self.auto_advance:
            return False
        if not all([node.alive and node.nmt_state is _OP and not node.rpdo_length_errors
                    for node in self.nodes]):
            return False
        return not any([pdo.drop for _, pdo in self._direct_tpdos])

    def direct_tpdo_layout(self) -> list[tuple[int, int, str, bool]]:
        """(COB-ID, payload bytes, struct format, FD) of each TPDO :meth:`direct_sync` answers
        with, in its order (node order, then PDO number)."""
        self._fresh()
        return [(pdo.cob_id, pdo.packer.size, pdo.packer.format, node.can_fd)
                for node, pdo in self._direct_tpdos]

    def direct_sync(self) -> list[tuple]:
        """What a SYNC does at the drives (latch the pending RPDOs, refresh the actual values),
        answered with the TPDO values instead of frames: one tuple per TPDO, in the order of
        :meth:`direct_tpdo_layout` (the master accounts their frames on the hub). Only when
        :meth:`direct_ready`."""
        if self._stale:
            self._fresh()
        self.sync_watch.seen_all(self._node_ids, self.time)  # (every node is OPERATIONAL)
        self._sync_work(refresh=False, watch=False)  # the nodes' objects: for frames only
        cols = self._columns(self._needed_direct)
        if self._direct_zip is not None:
            return list(zip(*[cols[c] for c in self._direct_zip], strict=True))
        out = []
        for (node, pdo), plan in zip(self._direct_tpdos, self._direct_plans, strict=True):
            i, v = node.i, node.values
            out.append(tuple([v[k] if c is None else cols[c][i]
                              for c, k in zip(plan, pdo.keys, strict=True)]))
        return out

    def direct_receivers(self) -> list[tuple[int, int]]:
        """(COB-ID, node id) of every RPDO receiver :meth:`direct_rpdo` feeds, in its order
        (the COB-IDs of :attr:`direct_rpdos`, each with its receivers)."""
        self._fresh()
        return [(cob, node.node_id) for cob, targets in self._direct_rpdos.items()
                for node, _ in targets]

    def direct_rpdo(self, values: Sequence[tuple]) -> None:
        """The RPDO frames of a cycle delivered as the values each receiver would unpack (one
        tuple per receiver of :meth:`direct_receivers`, in that order; every COB-ID of
        :attr:`direct_rpdos` sent once): stored for the next SYNC, as the frames' handlers
        do (synchronous PDOs)."""
        if self._stale:
            self._fresh()
        for pdo, v in zip(self._direct_rx, values, strict=True):
            pdo.pending = v

    def _sync_work(self, refresh: bool = True, watch: bool = True) -> None:
        """A SYNC's work before the TPDOs: SYNC supervision (``watch``), the latched RPDOs,
        actual values (``refresh``: into the nodes' objects, which TPDO frames are packed
        from)."""
        if watch:
            self.sync_watch.seen(self.nodes, self.time)
        apply = self._apply_rpdo
        for node, pdo in self._valid_rpdos:
            if pdo.pending is not None and node.nmt_state is _OP and node.alive:
                apply(node, pdo, pdo.pending)
                pdo.pending = None
        if refresh:
            self._refresh_all()

    def _on_sync(self, msg: can.Message) -> None:
        if self.auto_advance:  # whole inner steps, whatever period the master configured
            self.advance(max(1, round(self.interpolation_period() / self.h)) * self.h)
        self._sync_work()
        frames = []
        for node in self.nodes:
            if node.nmt_state is not _OP or not node.alive:
                continue
            values = node.values
            for pdo in node.tpdos:
                tt = pdo.trans_type
                if not pdo.valid or tt > 240:
                    continue
                data = pdo.packer.pack(*[values[k] for k in pdo.keys])
                if tt == 0:
                    if data == pdo.last_data:
                        continue
                else:
                    pdo.sync_count += 1
                    if pdo.sync_count < tt:
                        continue
                    pdo.sync_count = 0
                pdo.last_data = data
                if pdo.drop:
                    pdo.drop -= 1
                    continue
                frames.append((pdo.cob_id, data, node))
        frames.sort(key=lambda f: f[0])  # arbitration order on the wire
        if self._lockstep:  # the burst in one call (drives/bus.py submit_many)
            self.bus.send_many([LockstepFrame(cob, data, node.can_fd, cob > 0x7FF)
                                for cob, data, node in frames])
            return
        for cob, data, node in frames:
            self.send(cob, data, node, node.can_fd)

    # ------------------------------------------------------------------ process image
    def _refresh_all(self) -> None:
        """Update, for every node, the computed objects its valid TPDOs map (SYNC path)."""
        cols = self._columns(self._needed)
        sw, pos = cols[_C_SW], cols[_C_POS]
        for node in self.nodes:
            i = node.i
            v = node.values
            v[_SW] = sw[i]
            v[_POS] = p = pos[i]
            need = node.tpdo_needs
            if need:  # anything beyond statusword and position actual
                if _VEL in need:
                    v[_VEL] = cols[_C_VEL][i]
                if _TQ in need:
                    v[_TQ] = cols[_C_TQ][i]
                if _TQ_DEM in need:
                    v[_TQ_DEM] = cols[_C_TQ_DEM][i]
                if _DEM in need or _FE in need:
                    v[_DEM] = cols[_C_DEM][i]
                    v[_FE] = cols[_C_FE][i]
                v[_POS_DEM] = p

    def _columns(self, needed: frozenset) -> list:
        """The computed TPDO objects of every axis as columns (lists of n ints, indexed by the
        ``_C_*`` codes; the ones not in ``needed`` are None). The statusword is
        :meth:`DriveNode.statusword_of` written out for all axes at once (this runs at every
        SYNC; a test holds the two equal)."""
        lp = self.loops
        # every axis' loop state as Python numbers at once (the float64 rows: same values)
        st = lp.st.tolist()
        enc, p_dem, sat = st[kernel.ST_ENC], st[kernel.ST_P_DEM], st[kernel.ST_SAT]
        mode, stopping = lp.mode, lp.stopping
        window = lp.fe_window.tolist()
        sw = []
        for node in self.nodes:
            i = node.i
            state = node.state
            bits = _SW_BASE[state]
            if state is _OE:
                m = mode[i]
                if m == 8:
                    bits |= _SW_FOLLOWS
                    fe = abs(p_dem[i] - enc[i])
                    if fe > window[i]:
                        bits |= _SW_FOLLOWING_ERROR
                    if fe <= node.values[_TARGET_WINDOW]:
                        bits |= _SW_TARGET_REACHED
                elif m == 9 or m == 10:
                    bits |= _SW_FOLLOWS
                if sat[i] or node.pos_clamped:
                    bits |= _SW_INTERNAL_LIMIT
            elif state is _QSA and not stopping[i]:
                bits |= _SW_TARGET_REACHED
            sw.append(bits)
        # (the loop state is float64 holding integral increments: int() is exact)
        pos = lp.enc.astype(np.int64).tolist()
        cols = [sw, pos, None, None, None, None, None, None]
        # Rounded half to even (np.rint, as Python's round) and clamped to the object's type,
        # for all axes in one go.
        if _C_VEL in needed:
            counts = np.rint(self.plant.qd * lp.prm[kernel.PRM_KC])
            values = counts.tolist()
            if all([_I32_MIN <= c <= _I32_MAX for c in values]):  # (no clamping: ints as they are)
                cols[_C_VEL] = [int(c) for c in values]
            else:  # (out of range or NaN: numpy's clamp and conversion, as always)
                cols[_C_VEL] = np.minimum(np.maximum(counts, _I32_MIN), _I32_MAX).astype(
                    np.int64).tolist()
        if _C_TQ in needed or _C_TQ_DEM in needed:
            rated = [node.rated for node in self.nodes]
            if rated != self._rated:  # ‰ per motor N·m, recomputed when a rating changes
                self._rated = rated
                self._permille = np.array([1000.0 / r for r in rated])
            for code, row in ((_C_TQ, kernel.ST_TAU_M), (_C_TQ_DEM, kernel.ST_TAU_CMD)):
                if code in needed:
                    permille = np.rint(lp.st[row] * self._permille)
                    values = permille.tolist()
                    if all([-32768.0 <= c <= 32767.0 for c in values]):
                        cols[code] = [int(c) for c in values]
                    else:
                        cols[code] = np.minimum(np.maximum(permille, -32768.0), 32767.0).astype(
                            np.int64).tolist()
        if _C_DEM in needed or _C_FE in needed:
            dem = cols[_C_DEM] = [round(d) for d in p_dem]
            cols[_C_FE] = [d - p if m == 8 else 0 for d, p, m in zip(dem, pos, mode, strict=True)]
        cols[_C_POS_DEM] = pos
        return cols

    def refresh_node(self, node: DriveNode) -> None:
        """Update ``node``'s computed objects (statusword, actual values) from the axis state."""
        lp = self.loops
        i = node.i
        vel = round(float(self.plant.qd[i]) * lp.kc[i])
        self._fill(node, int(lp.enc[i]), vel, lp.tau_m[i], lp.tau_cmd[i], lp.p_dem[i], lp.mode[i])

    @staticmethod
    def _fill(node: DriveNode, pos: int, vel: int, tau: float, dem: float, pdem: float, mode: int):
        v = node.values
        k = 1000.0 / node.rated
        v[(0x6064, 0)] = v[(0x6063, 0)] = pos
        v[(0x606C, 0)] = max(min(vel, _I32_MAX), _I32_MIN)
        v[(0x6077, 0)] = max(min(round(tau * k), 32767), -32768)
        v[(0x6074, 0)] = max(min(round(dem * k), 32767), -32768)
        p = round(pdem)
        v[(0x6062, 0)] = p
        v[(0x60F4, 0)] = p - pos if mode == 8 else 0
        v[(0x6041, 0)] = node.statusword()

    # ------------------------------------------------------------------ time
    def interpolation_period(self) -> float:
        """The first node's cycle period: 0x1006 (µs) if set, else 0x60C2 [s]."""
        v = self.nodes[0].values
        us = v[(0x1006, 0)]
        if us:
            return us * 1e-6
        return v[(0x60C2, 1)] * 10.0 ** v[(0x60C2, 2)]

    def advance(self, period_s: float) -> None:
        """Run the inner loops and the plant for ``period_s`` seconds (a multiple of the inner
        step), then supervision, heartbeats and event-driven TPDOs."""
        n = round(period_s / self.h)
        if n < 1 or abs(n * self.h - period_s) > 1e-9 * max(1.0, period_s):
            raise ConfigurationError(
                f"advance({period_s}) is not a multiple of the inner step {self.h}"
            )
        if self._stale:  # (its supervision sends the event-driven TPDOs)
            self._fresh()
        lp = self.loops
        plant = self.plant
        locked = lp.locked
        any_locked = lp.any_locked
        if self.compiled:
            sp = lp.setpoints()
            if not any_locked and plant.compiled:  # the hot path: one compiled call per period
                tau = plant.run_compiled(n, self.h, sp, lp.prm, lp.st)
            elif any_locked and bool(locked.all()):  # every brake closed (after a stop)
                tau = plant.run_held_compiled(n, self.h, sp, lp.prm, lp.st)
            else:  # compiled loops, plant in Python (brakes closed, external force model)

                def step(q: list, qd: list) -> np.ndarray:
                    return lp.step_compiled(np.array(q), np.array(qd), sp)

                tau = self._run_python(n, step, locked, any_locked)
        else:  # the pure-Python reference
            tau = self._run_python(n, lp.step, locked, any_locked)
        self.tau_joint = tau
        self._steps += n
        self.time = self._steps * self.h
        if self.hub is not None:
            self.hub.time = self.time
        self._supervise()

    def _run_python(self, n: int, step, locked: np.ndarray, any_locked: bool) -> np.ndarray:
        plant = self.plant
        if not any_locked:
            return plant.run_free(n, step)
        all_locked = bool(locked.all())
        tau = self.tau_joint
        for _ in range(n):
            tau = np.array(step(plant.q.tolist(), plant.qd.tolist()))
            plant.step(tau, locked, all_locked, any_locked)
        return tau

    def _supervise(self) -> None:
        lp = self.loops
        nodes = self.nodes
        tripped = lp.fe_tripped.tolist()  # (a list: numpy's any() costs more than six compares)
        if any(tripped):
            for i in [k for k, t in enumerate(tripped) if t]:
                fe = lp.p_dem[i] - lp.enc[i]
                nodes[i].fault(
                    EmcyCode.FOLLOWING_ERROR,
                    f"following error {fe:.0f} increments exceeds window {lp.fe_window[i]:.0f}",
                )
                lp.fe_tripped[i] = False
        enc = lp.enc.tolist() if lp.limits_watched else ()
        watch = lp.limits_watched and (  # (every axis inside its limits, none stopping: no work)
            STOP in lp.code or not (all(map(le, lp.pos_lo, enc)) and all(map(le, enc, lp.pos_hi))))
        for i, code in enumerate(lp.code if watch else ()):
            if code in (OFF, RUN_CSP):
                continue
            if code != STOP and not lp.pos_lo[i] <= enc[i] <= lp.pos_hi[i]:
                nodes[i].fault(
                    EmcyCode.REFERENCE_LIMIT,
                    f"position {lp.enc[i]:.0f} outside software limits "
                    f"[{lp.pos_lo[i]:.0f}, {lp.pos_hi[i]:.0f}]",
                )
            elif code == STOP:
                w = abs(float(self.plant.qd[i]) * lp.gear[i])
                if (lp.stop_ref[i] == 0.0 and w <= 2.0 * lp.decel_h[i] + 1e-6) or (
                    self.time - nodes[i].stop_started > STOP_TIMEOUT_S
                ):
                    # standstill, or the ramp cannot be followed (no torque): brake anyway
                    nodes[i].stop_complete()
        now = self.time
        self.sync_watch.check(nodes, now)
        due = now + 1e-12
        for node in nodes:  # DriveNode.check_heartbeats, called only when it has work to do
            if not node.alive:
                continue
            if node.hb_period > 0 and due >= node.hb_next:
                node.check_heartbeats(now)
                continue
            for entry in node.consumers:
                last = entry[2]
                if last is not None and now - last > entry[1] + 1e-12:
                    node.check_heartbeats(now)
                    break
        if self._event_tpdos:
            self._send_event_tpdos(now)

    def _send_event_tpdos(self, now: float) -> None:
        refreshed = False
        for node in self.nodes:
            if node.nmt_state is not _OP or not node.alive:
                continue
            for pdo in node.tpdos:
                if not pdo.valid or pdo.trans_type < 254:
                    continue
                if not refreshed:
                    self._refresh_all()
                    refreshed = True
                data = pdo.packer.pack(*[node.values[k] for k in pdo.keys])
                timer = pdo.event_timer_ms / 1000.0
                if data != pdo.last_data or (timer > 0 and now - pdo.last_sent >= timer - 1e-12):
                    pdo.last_data = data
                    pdo.last_sent = now
                    if pdo.drop:
                        pdo.drop -= 1
                        continue
                    self.send(pdo.cob_id, data, node, node.can_fd)

    # ------------------------------------------------------------------ read-out
    @property
    def q(self) -> np.ndarray:
        """True joint positions (n,) rad (a copy)."""
        return self.plant.q.copy()

    @property
    def qd(self) -> np.ndarray:
        """True joint velocities (n,) rad/s (a copy)."""
        return self.plant.qd.copy()

    @property
    def qdd(self) -> np.ndarray:
        """Joint accelerations of the last step (n,) rad/s² (a copy)."""
        return self.plant.qdd.copy()

    def snapshot(self) -> PlantState:
        """The true state now."""
        return PlantState(
            self.time,
            self.plant.q.copy(),
            self.plant.qd.copy(),
            np.array(self.tau_joint, dtype=float),
            tuple(node.state for node in self.nodes),
            tuple(c == OFF for c in self.loops.code),
        )

    def cycle_frames(self) -> list[FrameSpec]:
        """The synchronous TPDO frames the present configuration sends per SYNC (all nodes)."""
        frames = []
        for node in self.nodes:
            for pdo in node.tpdos:
                if pdo.valid and pdo.trans_type <= 240:
                    name = f"TPDO{pdo.number} node {node.node_id}"
                    frames.append(FrameSpec(pdo.length, fd=node.can_fd, name=name))
        return frames

    # ------------------------------------------------------------------ fault injection
    def drop_tpdo(self, node_id: int, pdo: int = 1, count: int = 1) -> None:
        """Lose the next ``count`` transmissions of TPDO ``pdo`` (1..4) of ``node_id``."""
        self.node(node_id).tpdos[pdo - 1].drop += count

    def stop_heartbeat(self, node_id: int) -> None:
        """``node_id`` stops producing heartbeats (everything else goes on)."""
        self.node(node_id).heartbeat_enabled = False

    def kill_node(self, node_id: int) -> None:
        """``node_id`` goes silent (no frames in or out); its power stage turns off."""
        node = self.node(node_id)
        node.alive = False
        self.loops.powered[node.i] = self.loops.active[node.i] = False
        self.loops.stopping[node.i] = False
        self.loops.reconfigure()

    def inject_fault(
        self, node_id: int, code: EmcyCode = EmcyCode.MOTOR_TEMPERATURE, persistent: bool = False
    ) -> None:
        """Make ``node_id`` fault with EMCY ``code`` (``persistent``: fault reset is refused)."""
        self.node(node_id).fault(code, f"injected {code.name}", persistent)

    def clear_persistent_fault(self, node_id: int) -> None:
        """Let a later fault reset of ``node_id`` succeed."""
        self.node(node_id).persistent_fault = False

    def set_external_torque(self, tau: np.ndarray) -> None:
        """Joint-side disturbance torque (n,) N·m added in the plant from now on."""
        self.plant.set_external_torque(tau)

    # ------------------------------------------------------------------ steady-state blocks
    # (the block path: many whole lock-step cycles in one compiled call, kernel.run_cycles)
    def _steady_statics(self) -> _SteadyStatics:
        """What the block path takes from the configuration, derived again only when it may
        have changed: a rebuilt dispatch (:attr:`direct_version`: PDO mappings, heartbeat
        consumers, NMT resets; the RPDO objects are replaced only then), a node object written
        with its side effects (:attr:`objects_version`: 0x607D, 0x60B0, 0x6067, 0x1006, 0x1017,
        0x1016, ratings, modes...) or the SYNC time-out factor."""
        key = (self.direct_version, self.objects_version, self.sync_watch.factor)
        cached = self._steady
        if cached is not None and cached.key == key:
            return cached
        ok = self._direct_zip is None or all(c in _STEADY_COLUMNS for c in self._direct_zip)
        targets = False
        checks, writes, refs = [], [], {}
        nodes, lp = self.nodes, self.loops
        for node in nodes:
            valid = [pdo for pdo in node.rpdos if pdo.valid]
            keys = [k for pdo in valid for k in pdo.keys]
            if len(set(keys)) != len(keys) or any(k not in _STEADY_KEYS for k in keys):
                ok = False
            targets |= _TARGET in keys
            for pdo in valid:
                checks.append((pdo, pdo.keys.index(_CW) if _CW in pdo.keys else -1))
                writes.append((node.i, pdo))
                for idx, k in enumerate(pdo.keys):
                    refs.setdefault(k, []).append((node.i, pdo, idx))
        # (the common layout: each node one valid RPDO, all alike: gathered and stored by zips)
        uniform = [pdo for _, pdo in writes]
        if len(uniform) != len(nodes) or [i for i, _ in writes] != list(range(len(nodes))) \
                or len({pdo.keys for pdo in uniform}) != 1:
            uniform = None
        vals = [node.values for node in nodes]
        rated = [node.rated for node in nodes]
        n = len(nodes)
        ax = np.zeros((kernel.N_AX, n))
        for row, k in _AX_STATIC:
            ax[row] = [v[k] for v in vals]
        ax[kernel.AX_RATED] = rated
        ax[kernel.AX_CM] = lp.cm
        ax[kernel.AX_PERMILLE] = [1000.0 / r for r in rated]
        ax[kernel.AX_SW_BASE] = _SW_BASE[_OE]  # (every node: steady_ready holds)
        ax[kernel.AX_MODE] = lp.mode[0]
        ax[kernel.AX_POS_LO], ax[kernel.AX_POS_HI] = lp.pos_lo, lp.pos_hi
        factor = self.sync_watch.factor
        consumers = [(node.i, entry[0], entry[1]) for node in nodes for entry in node.consumers]
        statics = self._steady = _SteadyStatics(
            key, ok, targets, all(v[_PERIOD] for v in vals), tuple(pdo for pdo, _ in checks),
            tuple((pdo, at) for pdo, at in checks if at >= 0), tuple(writes), refs,
            None if uniform is None else tuple(uniform),
            [entry for node in nodes for entry in node.consumers],
            round(vals[0][_PERIOD] * 1e-6 / self.h), ax,
            np.array([node.hb_period for node in nodes], dtype=float),
            np.array([factor * v[_PERIOD] * 1e-6 for v in vals], dtype=float),
            frozenset(c[1] for c in consumers),
            np.array([c[0] for c in consumers], dtype=np.int64),
            np.array([c[2] for c in consumers], dtype=float))
        return statics

    def steady_ready(self, cw: int) -> bool:
        """The next cycles may run as a block (:meth:`run_steady`) while the master sends the
        controlword ``cw``: the direct exchange holds (:meth:`direct_ready`), drives and plant
        compiled, every node alive, OPERATIONAL and in OPERATION ENABLED in one cyclic mode
        (CSP or CST) with its brake open, no event-driven TPDO, one TPDO of computed objects
        per node, RPDOs of set-points only, each latched at the next SYNC (pending) with ``cw``
        leaving the state machine as it is, every node a SYNC consumer, heartbeat consumers of
        the master only."""
        self._fresh()
        lp = self.loops
        if not (self.compiled and self.plant.compiled and self._lockstep and self.hub is not None
                and self.hub.timing is not None and not self._event_tpdos
                and self._direct_zip is not None and not lp.any_locked):
            return False
        code = lp.code[0]
        if code not in (RUN_CSP, kernel.RUN_CST) or any(c != code for c in lp.code):
            return False
        statics = self._steady_statics()
        if not statics.ok or not statics.periods or (statics.targets and code != RUN_CSP):
            return False
        if not self.direct_ready():
            return False
        # (the controlword evaluated last with this one, in this state, changed nothing)
        if not all([node.state is _OE and node._cw_memo == (_OE, cw, node.prev_cw)
                    for node in self.nodes]):
            return False
        if None in [pdo.pending for pdo in statics.rpdos]:
            return False
        return all([pdo.pending[at] == cw for pdo, at in statics.cw_at])

    def cycle_times(self, k: int) -> np.ndarray:
        """(k + 1,) s: the clock at the SYNCs of the next ``k`` cycles of the present period
        (0x1006), and after the last one: exactly the values :meth:`advance` sets."""
        m = self._steady_statics().steps
        return (self._steps + np.arange(k + 1, dtype=np.int64) * m) * self.h

    def plan_block(self, k: int, master_period: float, master_next: float,
                   master_last: np.ndarray, master_timeout: float,
                   master_node: int) -> BlockPlan | None:
        """The clock (:meth:`cycle_times`) and the heartbeats of the next ``k`` cycles, and
        how many may run as a block before a supervision acts (:func:`vrc.drives.plan.
        plan_cycles`): the drives' own (their heartbeat producers, their consumers of the
        master's heartbeat, their SYNC time-out) and the master's as it tells them: node
        ``master_node`` sends a heartbeat every ``master_period`` s (0: none) from
        ``master_next`` s (NaN: at the next SYNC) and finds a drive silent after
        ``master_timeout`` s from ``master_last`` (n,) s (NaN: not seen yet). None when a drive
        consumes another node's heartbeat (not modelled in blocks)."""
        nodes = self.nodes
        statics = self._steady_statics()
        if statics.producers and statics.producers != {master_node}:
            return None
        n = len(nodes)
        times = np.empty(k + 1)
        mb = np.zeros(k, dtype=np.bool_)
        db = np.zeros((k, n), dtype=np.bool_)
        m_nxt, d_nxt, m_seen, d_seen = np.empty(k), np.empty((k, n)), np.empty(k), \
            np.empty((k, n))
        c_last = [math.nan if entry[2] is None else entry[2]
                  for node in nodes for entry in node.consumers]
        limit = plan_cycles(
            self._steps, statics.steps, self.h, times, float(master_period),
            float(master_next), np.array(master_last, dtype=float),
            float(master_timeout), statics.hb_period,
            np.array([node.hb_next for node in nodes], dtype=float),
            np.array([node.heartbeat_enabled and node.alive for node in nodes], dtype=np.bool_),
            statics.sync_timeout, statics.c_axis, statics.c_timeout,
            np.array(c_last, dtype=float), mb, db, m_nxt, d_nxt, m_seen, d_seen)
        return BlockPlan(int(limit), times, mb, db, m_nxt, d_nxt, m_seen, d_seen)

    def run_steady(self, k: int, times: np.ndarray, sent: dict, plan: BlockPlan,
                   costs: np.ndarray, n_tpdo: int, n_rpdo: int,
                   fused: tuple | None = None) -> tuple[int, np.ndarray, float, bool]:
        """Run up to ``k`` cycles as one block (only when :meth:`steady_ready`): SYNC work,
        TPDO values, drives and plant, the drives' heartbeats and the hub's accounting of
        every frame, as the direct exchange does them cycle by cycle (kernel.run_cycles),
        leaving every object as it would. ``times`` (k + 1,) s: :meth:`cycle_times`;
        ``sent``: RPDO object key → (k, n) ints, the values the master sends in each cycle
        (each latched at the next SYNC; the last ones are left pending); ``plan``: the
        heartbeats on the bus (:meth:`plan_block`, at least ``k`` cycles);
        ``costs`` (frames, 2): duration s and bits of the SYNC, the TPDOs, the RPDOs, the
        master's heartbeat and each node's heartbeat, in that order. Ends with a cycle at
        whose end supervision acts (following error, software limit): that cycle is run up to
        its supervision, which the caller then runs with :meth:`supervise_after` (after the
        master has taken the block's feedback). Returns (cycles run, TPDO values (done, N_TX,
        n) of each cycle, hub stamp of the last frame the master received in the block,
        whether it ended so). ``fused``: (kernel, extra arguments) of a caller's loop that
        also computes the set-points (a torque law's; it takes :func:`kernel.run_cycles`'
        arguments, then its own, and fills ``sent`` itself from the second cycle on)."""
        lp, plant, nodes = self.loops, self.plant, self.nodes
        n = len(nodes)
        statics = self._steady_statics()
        m = statics.steps
        sp = lp.setpoints()
        mode = lp.mode[0]
        # the SYNC work's constants and the nodes' stored set-points, one row per AX_* (the
        # kernel updates the stored ones in place)
        vals = [node.values for node in nodes]
        ax = statics.ax.copy()
        for row, key in _AX_STORED:
            if key in sent:  # (the kernel compares a latched value with the stored one)
                ax[row] = [v[key] for v in vals]
        ax[kernel.AX_CLAMPED] = [node.pos_clamped for node in nodes]
        rx = np.zeros((k, kernel.N_RX, n))
        cfg = np.zeros(kernel.N_CFG)
        # the values latched at each SYNC: what is pending now, then the block's own
        pending = {}
        uniform = statics.uniform
        for key in sent:
            if uniform is not None and key in uniform[0].keys:
                at = uniform[0].keys.index(key)
                now = pending[key] = [pdo.pending[at] for pdo in uniform]
            else:
                now = np.empty(n, dtype=np.int64)
                for i, pdo, idx in statics.refs.get(key, ()):
                    now[i] = pdo.pending[idx]
                now = pending[key] = now.tolist()
            row = _STEADY_KEYS[key]
            if row is not None:
                rx[0, row] = now
                rx[1:, row] = sent[key][:k - 1]
                if row in _RX_FLAGS:
                    cfg[_RX_FLAGS[row]] = 1.0
        cfg[kernel.CFG_LIMITS] = lp.limits_watched
        tx = np.zeros((k, kernel.N_TX, n))
        hub = np.array(accounting_state(self.hub))
        q, qd, qdd = plant.q.copy(), plant.qd.copy(), plant.qdd.copy()
        run, extra = (kernel.run_cycles, ()) if fused is None else fused
        done = run(k, m, self.h, times, sp, lp.prm, lp.st, q, qd, qdd, plant.tau_ext,
                   *plant._chain_args, rx, ax, cfg, tx, hub, costs, n_tpdo, n_rpdo,
                   plan.master_beats[:k], plan.drive_beats[:k], *extra)
        if not done:
            return 0, tx[:0], 0.0, False
        tripped = bool(cfg[kernel.CFG_TRIPPED])
        # --- what the Python path leaves in the objects after ``done`` cycles
        plant.q, plant.qd, plant.qdd = q, qd, qdd
        lp.sp[_SP_BACK] = sp[_SP_BACK]
        if mode == 8:
            lp.p_target = [int(t) for t in sp[kernel.SP_P_TARGET].tolist()]
        # (attributes and objects of all nodes set by C-level loops: map over the nodes)
        _each(setattr, nodes, repeat("pos_clamped"), map(bool, ax[kernel.AX_CLAMPED].tolist()))
        # (the last latched values: what was pending for a one-cycle block, else the block's)
        last = {}
        for key, now in pending.items():
            rows = sent[key][max(done - 2, 0):done]
            rows = (rows if rows.dtype == np.int64 else rows.astype(np.int64)).tolist()
            _each(setitem, vals, repeat(key), now if done == 1 else rows[0])
            last[key] = rows[-1]
        if uniform is not None:
            _each(setattr, uniform, repeat("pending"),
                  zip(*[last[key] for key in uniform[0].keys], strict=True))
        else:
            for i, pdo in statics.writes:
                pdo.pending = tuple([last[key][i] for key in pdo.keys])
        seen = float(plan.master_seen[done - 1])  # the master's last heartbeat in the block
        if seen == seen and statics.entries:  # (NaN: none)
            _each(setitem, statics.entries, repeat(2), repeat(seen))
        ran = done - 1 - tripped  # (the supervision of a tripped cycle is still to run)
        if ran >= 0:
            _each(setattr, nodes, repeat("hb_next"), plan.drive_next[ran].tolist())
        self.sync_watch.seen_all(self._node_ids, float(times[done - 1]))
        self.tau_joint = tx[done - 1, kernel.TX_TAU].copy()
        self._steps += done * m
        self.time = self._steps * self.h
        self.hub.time = self.time
        set_accounting_state(self.hub, hub.tolist())
        return done, tx[:done], float(hub[kernel.HUB_STAMP]), tripped

    def supervise_after(self) -> None:
        """The supervision at the end of the last cycle of a block that ended where it acts
        (:meth:`run_steady`), as :meth:`advance` runs it."""
        self._fresh()
        self._supervise()

    def steady_answer(self, tx_row: np.ndarray) -> list[tuple]:
        """The answer :meth:`direct_sync` gave at a block's cycle whose TPDO values are
        ``tx_row`` (N_TX, n) (:meth:`run_steady`)."""
        self._fresh()
        cols = tx_row.astype(np.int64).tolist()
        return list(zip(*[cols[_STEADY_COLUMNS[c]] for c in self._direct_zip], strict=True))


def _each(func, *iterables) -> None:
    """``func`` over ``iterables`` zipped, for its effect (a C-level loop)."""
    deque(map(func, *iterables), maxlen=0)


@dataclass(frozen=True)
class _SteadyStatics:
    """The block path's view of the configuration (:meth:`DriveSystem._steady_statics`, valid
    for ``key``): ``ok`` every node's RPDOs map set-points the kernel takes, each once, and its
    TPDO computed objects it gives; ``targets`` some node maps the CSP target; ``periods``
    every node has a communication cycle period; ``rpdos`` every valid RPDO, ``cw_at`` (RPDO,
    index of the controlword in it) of those that map it; ``writes`` (axis, RPDO) of every
    valid RPDO; ``refs`` object key → [(axis, RPDO, index)]: where the nodes' RPDOs carry it;
    ``uniform`` each node's one valid RPDO (node order) when all map the same objects, else
    None; ``entries`` every heartbeat-consumer entry (the nodes' lists, node order);
    ``steps`` inner steps per cycle;
    ``ax`` (N_AX, n) the kernel's constant rows; ``hb_period`` (n,) s the drives' heartbeat
    periods, ``sync_timeout`` (n,) s their SYNC time-outs; ``producers`` the nodes whose
    heartbeats the drives consume, ``c_axis``, ``c_timeout`` (entries,) each consumer entry's
    axis and time-out s (node order)."""

    key: tuple
    ok: bool
    targets: bool
    periods: bool
    rpdos: tuple
    cw_at: tuple
    writes: tuple
    refs: dict
    uniform: tuple | None
    entries: list
    steps: int
    ax: np.ndarray
    hb_period: np.ndarray
    sync_timeout: np.ndarray
    producers: frozenset
    c_axis: np.ndarray
    c_timeout: np.ndarray
