"""The CANopen master: boot, SDO configuration, then per cycle SYNC → TPDOs → law → RPDOs.

Start-up (NMT boot-up check, SDO writes of mode, limits, interpolation period, heartbeat and PDO
mapping) goes through the ``canopen`` package's SDO client, or on the lock-step bus through
:class:`~vrc.controller.master.lean_sdo.LockstepSdo`, which puts the same frames on the bus at a
third of the cost (``MasterConfig.sdo_reference`` keeps canopen's client). The cyclic path is
hand-made and lean: TPDOs are stored raw on reception and unpacked with precompiled structs when
the cycle reads them, RPDOs are packed from NumPy arrays (see :mod:`vrc.controller.master.pdo`).

The master is driven from outside, once per bus cycle::

    master.sync()               # SYNC; in lock-step every TPDO is in when this returns
    fb = master.feedback()      # decode, supervise (lost TPDO, heartbeat, EMCY, drive FAULT)
    master.command(cmd)         # the law's set-points → RPDOs (used while ENABLING/RUNNING)

On a lock-step bus (one with ``set_receive_callback``) frames are handled synchronously inside
``send``; on other buses (python-can ``virtual``, ``socketcan``) a ``can.Notifier`` thread
receives and :meth:`feedback` waits (bounded) for the cycle's TPDOs.

Any fault (EMCY, lost TPDO, heartbeat timeout, a drive in FAULT, a node that reboots or leaves
OPERATIONAL) turns the master to STOPPING: from then on every axis gets the quick-stop command,
so the drives ramp down and close their brakes; ``faults`` says which drive and why.
"""

from __future__ import annotations

import functools
import math
import struct
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import can
import canopen
import numpy as np
from canopen.sdo import SdoClient, SdoVariable
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError
from vrc.controller.master.errors import BootError, ConfigurationError
from vrc.controller.master.lean_sdo import LockstepSdo
from vrc.controller.master.pdo import SHARED_RPDO_COB, NodeImage, PdoLayout, build_images
from vrc.controller.master.state import CycleFeedback, MasterConfig, MasterState
from vrc.controller.master.supervision import Fault, FaultKind, HeartbeatConsumer, decode_emcy
from vrc.controller.servo.laws import ServoCommand
from vrc.drives.axis import AxisParams, Scaling
from vrc.drives.bus import LockstepBus, LockstepFrame
from vrc.drives.cia402 import (
    COB_NMT,
    COB_SYNC,
    PDO_NOT_VALID,
    POWERED_STATES,
    Controlword,
    EmcyCode,
    NmtCommand,
    NmtState,
    Obj,
    OpMode,
    SdoAbortCode,
    State402,
    cob_rpdo,
    cob_tpdo,
    decode_state,
)
from vrc.drives.eds import load_od


@dataclass
class _Rx:
    """One expected TPDO of one axis: its last payload and the cycle it arrived in."""

    slot: int
    data: bytes
    stamp: int = -1  # cycle number of the last reception
    codec: struct.Struct | None = None  # this axis's layout of the PDO


@dataclass(frozen=True)
class _DirectLink:
    """How the cyclic exchange with in-process drives goes without frames (see
    :meth:`CanopenMaster.attach_drives`), valid for one ``direct_version`` of the drives.

    ``tpdo_rows[j]``: for each slot of TPDO group ``j``, the index of its values in the drives'
    :meth:`~vrc.drives.system.DriveSystem.direct_sync` answer; ``tx_plan``: (RPDO group, slot)
    of each receiver of ``direct_rpdo``, in the drives' order;
    ``*_costs``: (duration s, bits) of the frames the hub accounts, in wire order."""

    hub: object
    sync_cost: tuple
    tpdo_costs: tuple
    tpdo_rows: tuple
    restore: tuple  # (rx, index): the payload of rx from a direct answer
    tx_plan: tuple
    rpdo_costs: tuple
    ranged: tuple  # the fields whose values must fit an INTEGER32 (packed as "i")


@dataclass(frozen=True)
class _RxGroup:
    """TPDO ``k`` of every axis (same layout on each): decoded with one struct over the joined
    payloads, so a cycle's feedback costs one unpack, not one per frame and field."""

    rxs: tuple[_Rx, ...]  # in slot order
    codec: struct.Struct
    fields: tuple[str, ...]


@dataclass(frozen=True)
class _TxGroup:
    """RPDO ``k`` of every axis: packed with one struct, then cut into per-node frames (or sent
    as one frame when the PDO is shared by all axes)."""

    cob_ids: tuple[int, ...]
    codec: struct.Struct
    fields: tuple[str, ...]
    size: int
    fd: bool
    shared: bool


class CanopenMaster:
    """CANopen master of ``len(params)`` CiA 402 drives on ``bus`` (see the module doc).

    ``params`` (one :class:`drives.AxisParams` per axis) give the unit scaling and limits;
    ``clock()`` returns the time base in s of supervision (the virtual channel clock in lock-step).
    """

    def __init__(
        self,
        bus: can.BusABC,
        params: Sequence[AxisParams],
        config: MasterConfig,
        clock: Callable[[], float],
    ) -> None:
        if len(params) != len(config.node_ids):
            raise ConfigurationError(
                f"{len(params)} axis parameter sets for {len(config.node_ids)} nodes")
        self.bus = bus
        self.params = tuple(params)
        self.config = config
        self.clock = clock
        self.n = len(params)
        self.scaling = Scaling(self.params)
        self.state = MasterState.INIT
        self.faults: list[Fault] = []
        self.emcy_log: list[Fault] = []
        self.booted: set[int] = set()
        self.cycle = 0
        self.heartbeats = HeartbeatConsumer(config.node_ids, config.heartbeat_consumer_s)
        self._slot = {node: i for i, node in enumerate(config.node_ids)}
        self._images = build_images(config.node_ids, config.torque_mode, config.feedforward,
                                    config.fd)
        self._rx: dict[int, _Rx] = {}
        self._rx_groups: list[_RxGroup] = []
        self._tx_groups: list[_TxGroup] = []
        self._build_exchange()
        # Input process image (bus units): one tuple of ints per field, one entry per axis.
        zeros = self._unmapped = (0,) * self.n  # the value of a field no TPDO maps
        self._img: dict[str, tuple[int, ...]] = dict.fromkeys(
            ("sw", "position", "velocity", "torque"), zeros)
        self._sw_seen: tuple | None = None
        self._states_seen: tuple = ()
        self._states_checked: tuple | None = None
        self._state_checked: MasterState | None = None
        self._cw = [0] * self.n
        self._zeros = [0] * self.n
        self._cw_enable = [int(Controlword.ENABLE_OPERATION)] * self.n
        self._cw_quick_stop = [int(Controlword.QUICK_STOP)] * self.n
        self._cw_disable = [int(Controlword.DISABLE_VOLTAGE)] * self.n
        self._permille_per_nm = 1.0 / self.scaling.nm_per_permille
        self._ppn = self._permille_per_nm.tolist()
        self._cpr = self.scaling.counts_per_rad.tolist()
        self._tx_fields = frozenset(f for g in self._tx_groups for f in g.fields)
        self._prev_q: np.ndarray | None = None
        self._last_q = np.zeros(self.n)
        self._received = 0
        self._expected = len(self._rx)
        self._last_stamp = 0.0
        self.bus_idle_at = 0.0
        self._hb_queue: list[int] = []
        hb_ms = config.heartbeat_ms if config.master_heartbeat_ms is None \
            else config.master_heartbeat_ms
        self.heartbeat_period = hb_ms / 1000.0  # s, 0: the master produces no heartbeat
        self._hb_next: float | None = None
        self._all_in = threading.Event()
        # the block path's: RPDO field name → object key; (link, frame costs)
        self._rpdo_keys = {e.name: (int(e.index), e.sub) for layout in self._images[0].rpdos
                           for e in layout.entries if e.name}
        self._block_costs: tuple | None = None
        # canopen network for SDO only; frames reach it through our receive hook.
        # (one SDO client per node, not a whole canopen.RemoteNode: the master handles the
        # node's heartbeats, EMCY and PDOs itself, and a RemoteNode's PDO maps cost start-up)
        self.network = canopen.Network(bus)
        self.sdo_clients: dict[int, SdoClient] = {}
        for node in config.node_ids:
            client = SdoClient(0x600 + node, 0x580 + node, load_od(node))  # (EDS parsed once)
            client.RESPONSE_TIMEOUT = 0.3
            client.network = self.network
            self.network.subscribe(client.tx_cobid, client.on_response)
            self.sdo_clients[node] = client
        # expedited transfers without canopen's streams where answers come inside send
        self._lean_sdo = LockstepSdo(bus, self.sdo_clients) if isinstance(bus, LockstepBus) \
            and not config.sdo_reference else None
        self._notifier: can.Notifier | None = None
        self._drives = None  # in-process drives for the direct exchange (attach_drives)
        self._link: _DirectLink | None = None
        self._link_version = -1
        self._fed_direct = False  # this cycle's TPDO values came directly
        self._direct_rows: tuple | None = None  # (link, answer): rx payloads not yet set
        # On the lock-step bus frames need not be python-can messages (drives/bus.py).
        self._frame = LockstepFrame if isinstance(bus, LockstepBus) else _message
        self._send_many = bus.send_many if isinstance(bus, LockstepBus) else None
        # (set before the first frame: _on_frame reads it)
        self.threaded = not hasattr(bus, "set_receive_callback")
        self._receive = self._on_frame  # (one bound method: the direct exchange checks it)
        if self.threaded:
            self._notifier = can.Notifier(bus, [self._receive], timeout=0.05)
        else:
            bus.set_receive_callback(self._receive)

    # ------------------------------------------------------------------ reception

    def _build_exchange(self) -> None:
        n = self.n
        first = self._images[0]
        for j, layout in enumerate(first.tpdos):
            rxs = []
            for img in self._images:
                rx = _Rx(self._slot[img.node], bytes(img.tpdos[j].size),
                         codec=img.tpdos[j].codec)
                self._rx[img.tpdos[j].cob_id] = rx
                rxs.append(rx)
            self._rx_groups.append(_RxGroup(tuple(rxs), _repeat(layout.codec, n), layout.fields))
        for j, layout in enumerate(first.rpdos):
            shared = layout.cob_id == SHARED_RPDO_COB
            cob_ids = (layout.cob_id,) if shared else tuple(
                img.rpdos[j].cob_id for img in self._images)
            codec = _repeat(layout.codec, n)
            if shared:  # each axis's slice without the dummies that skip the other slices
                slice_fmt = "".join(c for c in layout.codec.format if c not in "<x0123456789")
                codec = struct.Struct("<" + slice_fmt * n)
            self._tx_groups.append(_TxGroup(cob_ids, codec, layout.fields, layout.size,
                                            layout.fd, shared))

    def _on_frame(self, msg: can.Message) -> None:
        """Route one received frame (runs inside ``send`` in lock-step, else in the Notifier)."""
        cob = msg.arbitration_id
        self._last_stamp = msg.timestamp
        rx = self._rx.get(cob)
        if rx is not None:
            rx.data = msg.data
            rx.stamp = self.cycle
            self._received += 1
            if self._received >= self._expected and self.threaded:
                self._all_in.set()
            return
        func, node = cob & 0x780, cob & 0x7F
        if func == 0x700 and node in self._slot:
            state = msg.data[0] if msg.data else 0
            active = self.state in (MasterState.ENABLING, MasterState.RUNNING)
            if state == NmtState.BOOTUP:  # not a heartbeat: monitoring starts with the first
                self.booted.add(node)
                if active:
                    self._fault(Fault(FaultKind.NMT_STATE, node, self.clock(),
                                      detail="node rebooted (boot-up message)"))
                return
            # Stamped on the master's clock, the one supervision runs on (virtual in lock-step
            # and in paced runs, where frame time stamps are wall-clock).
            self.heartbeats.beat(node, state, self.clock())
            watched = active or self.state in (MasterState.STOPPING, MasterState.STOPPED)
            if watched and state != NmtState.OPERATIONAL and not any(
                f.kind is FaultKind.NMT_STATE and f.node == node for f in self.faults
            ):
                try:
                    name = NmtState(state).name
                except ValueError:
                    name = f"0x{state:02X}"
                self._fault(Fault(FaultKind.NMT_STATE, node, self.clock(),
                                  detail=f"heartbeat reports {name}"))
                if state in (NmtState.STOPPED, NmtState.PRE_OPERATIONAL):
                    # Outside OPERATIONAL the node takes no PDO, so not the quick stop either:
                    # readmit it, so that its axis too ramps down under control.
                    self._nmt(NmtCommand.START, node)
            return
        if func == 0x080 and node in self._slot:
            self._on_emcy(node, msg)
            return
        lean = self._lean_sdo
        if lean is not None and cob == lean.expect:
            lean.on_reply(msg.data)
            return
        self.network.notify(cob, msg.data, msg.timestamp)

    def _on_emcy(self, node: int, msg: can.Message) -> None:
        code, register, _ = decode_emcy(msg.data)
        if code == EmcyCode.ERROR_RESET:
            return
        try:
            name = EmcyCode(code).name.lower().replace("_", " ")
        except ValueError:
            name = "unknown code"
        fault = Fault(FaultKind.EMCY, node, self.clock(), code, register, name)
        self.emcy_log.append(fault)
        self._fault(fault)

    def emergency_stop(self, source: str) -> None:
        """E-STOP: every axis gets the quick-stop command from the next cycle on, as for a
        fault (node 0 = the whole bus; ``source`` says who pressed it)."""
        self._fault(Fault(FaultKind.EMERGENCY_STOP, 0, self.clock(), detail=source))

    def _fault(self, fault: Fault) -> None:
        self.faults.append(fault)
        if self.state in (MasterState.ENABLING, MasterState.RUNNING, MasterState.CONFIGURED):
            self.state = MasterState.STOPPING

    # ------------------------------------------------------------------ start-up

    def boot(self) -> None:
        """Make sure every node has booted (boot-up seen, or reset it and wait for one)."""
        missing = [n for n in self.config.node_ids if n not in self.booted]
        if missing:
            self._nmt(NmtCommand.RESET_NODE, 0)
            self._wait(lambda: all(n in self.booted for n in self.config.node_ids), 1.0)
        missing = [n for n in self.config.node_ids if n not in self.booted]
        if missing:
            raise BootError(f"no boot-up from node(s) {', '.join(map(str, missing))}")

    def configure(self) -> None:
        """SDO configuration of every node (mode, limits, period, heartbeat, PDO mapping), then
        NMT start. Raises :class:`ConfigurationError` naming node, object and abort code."""
        for img in self._images:
            self._configure_node(img, self._slot[img.node])
        self._nmt(NmtCommand.START, 0)
        self.state = MasterState.CONFIGURED
        # Heartbeat producers are switched on one node per cycle, so the six heartbeats fall in
        # six different cycles instead of piling onto one (a 6-frame burst every period).
        self._hb_queue = list(self.config.node_ids)
        # The SDO burst occupies the bus until its last frame's time stamp (lock-step timing).
        self.bus_idle_at = self._last_stamp

    def _configure_node(self, img: NodeImage, slot: int) -> None:
        node, p, cfg = img.node, self.params[slot], self.config
        supported = self._read(node, Obj.SUPPORTED_DRIVE_MODES, 0)
        mode = OpMode.CST if cfg.torque_mode else OpMode.CSP
        if not supported & (1 << (mode - 1)):
            raise ConfigurationError(
                f"node {node}: mode {mode.name} not in 0x6502 = {supported:#x}")
        self._write(node, Obj.MODES_OF_OPERATION, 0, int(mode))
        period_us = round(cfg.cycle_s * 1e6)
        self._write(node, Obj.COMM_CYCLE_PERIOD, 0, period_us)
        value, index = _interpolation_period(cfg.cycle_s)
        self._write(node, Obj.INTERPOLATION_PERIOD, 1, value)
        self._write(node, Obj.INTERPOLATION_PERIOD, 2, index)
        self._write(node, Obj.PRODUCER_HEARTBEAT, 0, 0)  # started staggered, see sync()
        if self.heartbeat_period > 0:  # the drive watches the master's heartbeat
            consumer_ms = max(1, round(cfg.heartbeat_consumer_s * 1000))
            self._write(node, Obj.CONSUMER_HEARTBEAT, 1,
                        (cfg.master_node & 0x7F) << 16 | min(consumer_ms, 0xFFFF))
        self._write(node, Obj.MAX_TORQUE, 0, int(min(65535, p.peak_torque / p.rated_torque * 1000)))
        lo, hi = (int(c) for c in np.rint(np.array([p.q_min, p.q_max]) * p.counts_per_rad))
        self._write(node, Obj.SOFTWARE_POSITION_LIMIT, 1, lo)
        self._write(node, Obj.SOFTWARE_POSITION_LIMIT, 2, hi)
        if cfg.following_error_window is not None:
            window = round(cfg.following_error_window * p.counts_per_rad)
            self._write(node, Obj.FOLLOWING_ERROR_WINDOW, 0, window)
        if cfg.following_error_timeout_ms is not None:
            self._write(node, Obj.FOLLOWING_ERROR_TIMEOUT, 0, int(cfg.following_error_timeout_ms))
        used_r = {lay.k: lay for lay in img.rpdos}
        used_t = {lay.k: lay for lay in img.tpdos}
        for k in range(1, 5):
            self._map_pdo(node, Obj.RPDO_COMM + k - 1, Obj.RPDO_MAP + k - 1,
                          used_r.get(k), cob_rpdo(k, node))
            self._map_pdo(node, Obj.TPDO_COMM + k - 1, Obj.TPDO_MAP + k - 1,
                          used_t.get(k), cob_tpdo(k, node))
        shown = self._read(node, Obj.MODES_OF_OPERATION_DISPLAY, 0)
        if shown != mode:
            raise ConfigurationError(
                f"node {node}: 0x6061 shows mode {shown}, expected {int(mode)}")

    def _map_pdo(self, node: int, comm: int, mapping: int, layout: PdoLayout | None,
                 default_cob: int) -> None:
        """CiA 301 re-mapping: invalidate, clear, write entries, count, type 1, validate."""
        if layout is None:
            self._write(node, comm, 1, default_cob | PDO_NOT_VALID)
            return
        self._write(node, comm, 1, layout.cob_id | PDO_NOT_VALID)
        self._write(node, mapping, 0, 0)
        for i, entry in enumerate(layout.entries, start=1):
            self._write(node, mapping, i, entry.mapping)
        self._write(node, mapping, 0, len(layout.entries))
        self._write(node, comm, 2, 1)  # synchronous, every SYNC
        self._write(node, comm, 1, layout.cob_id)

    def _write(self, node: int, index: int, sub: int, value: int) -> None:
        try:
            if self._lean_sdo is not None and self._lean_sdo.download(node, index, sub, value):
                return
            var = self.sdo_clients[node][index]
            var = var[sub] if not isinstance(var, SdoVariable) else var
            var.raw = value
        except SdoAbortedError as exc:
            raise ConfigurationError(
                f"node {node}: SDO write {index:#06x}:{sub} = {value} refused: "
                f"{_abort_name(exc.code)}") from None
        except SdoCommunicationError as exc:
            raise BootError(
                f"node {node}: no SDO answer writing {index:#06x}:{sub} ({exc})") from None

    def _read(self, node: int, index: int, sub: int) -> int:
        try:
            if self._lean_sdo is not None:
                return int(self._lean_sdo.upload(node, index, sub))
            var = self.sdo_clients[node][index]
            var = var[sub] if not isinstance(var, SdoVariable) else var
            return int(var.raw)
        except SdoAbortedError as exc:
            raise ConfigurationError(
                f"node {node}: SDO read {index:#06x}:{sub} refused: {_abort_name(exc.code)}"
            ) from None
        except SdoCommunicationError as exc:
            raise BootError(
                f"node {node}: no SDO answer reading {index:#06x}:{sub} ({exc})") from None

    def _nmt(self, command: NmtCommand, node: int) -> None:
        self.bus.send(self._frame(COB_NMT, bytes([int(command), node]), False))

    def _wait(self, done: Callable[[], bool], timeout: float) -> None:
        """Threaded buses: poll ``done`` up to ``timeout`` s (lock-step: already decided)."""
        if not self.threaded:
            return
        event = threading.Event()
        for _ in range(int(timeout / 0.005)):
            if done():
                return
            event.wait(0.005)

    def enable(self) -> None:
        """Start walking every axis to OPERATION ENABLED (over the next cycles' controlwords)."""
        if self.state is MasterState.CONFIGURED:
            self.state = MasterState.ENABLING

    def recover(self) -> None:
        """After a stop: forget the faults and enable again (fault reset where needed). A node
        that stays silent or refuses the reset is detected again by the next cycles."""
        if self.state in (MasterState.STOPPING, MasterState.STOPPED):
            self.faults.clear()
            self.heartbeats = HeartbeatConsumer(self.config.node_ids,
                                                self.config.heartbeat_consumer_s)
            self.state = MasterState.ENABLING

    # ------------------------------------------------------------------ cycle

    def sync(self) -> None:
        """Start a bus cycle: send SYNC (lock-step: every TPDO has arrived on return)."""
        if self._hb_queue:
            self._write(self._hb_queue.pop(0), Obj.PRODUCER_HEARTBEAT, 0,
                        int(self.config.heartbeat_ms))
        self.cycle += 1
        self._received = 0
        if self.threaded:
            self._all_in.clear()
        link = self._direct()
        if link is not None:
            self._sync_direct(link)
        else:
            self._fed_direct = False
            if self._direct_rows is not None:
                self._restore_rx()
            self.bus.send(self._frame(COB_SYNC, b"", False))
        if self.heartbeat_period > 0 and self.state is not MasterState.INIT:
            self._produce_heartbeat()

    def _produce_heartbeat(self) -> None:
        """Send the master's heartbeat when due (on the master's clock; a late cycle sends one
        heartbeat, not a burst)."""
        now = self.clock()
        if self._hb_next is not None and now + 1e-9 < self._hb_next:
            return
        self._hb_next = (now if self._hb_next is None else max(self._hb_next, now - 1e-9)) \
            + self.heartbeat_period
        self.bus.send(self._frame(0x700 + (self.config.master_node & 0x7F),
                                  bytes([int(NmtState.OPERATIONAL)]), False))

    def feedback(self) -> CycleFeedback:
        """Decode this cycle's TPDOs and supervise: a missing TPDO, an expired heartbeat or a
        drive in FAULT stops the motion (the :class:`Fault` goes to ``faults``)."""
        if self.threaded and self._received < self._expected:
            self._all_in.wait(self.config.tpdo_wait_s)
        now = self.clock()
        complete = True
        cycle = self.cycle
        img = self._img
        for group in () if self._fed_direct else self._rx_groups:
            for rx in group.rxs:
                if rx.stamp != cycle:  # its previous payload stays in the join below
                    complete = False
                    if self.state in (MasterState.RUNNING, MasterState.ENABLING):
                        node = self.config.node_ids[rx.slot]
                        self._fault(Fault(FaultKind.TPDO_LOST, node, now,
                                          detail=f"no TPDO {group.fields} after SYNC {cycle}"))
            flat = group.codec.unpack(b"".join([rx.data for rx in group.rxs]))
            nf = len(group.fields)
            for j, name in enumerate(group.fields):
                img[name] = flat[j::nf]
        for node in self.heartbeats.expired(now):
            if not any(f.kind is FaultKind.HEARTBEAT_LOST and f.node == node for f in self.faults):
                self._fault(Fault(FaultKind.HEARTBEAT_LOST, node, now,
                                  detail=f"silent for more than {self.heartbeats.consumer_time} s"))
        sw = img["sw"]
        if sw == self._sw_seen:  # the statuswords rarely change: decode once
            states = self._states_seen
        else:
            states = self._states_seen = tuple(map(_decode_state, sw))
            self._sw_seen = sw
        sc = self.scaling
        q = np.array(img["position"], dtype=float) / sc.counts_per_rad
        if self.config.torque_mode:
            qd = np.array(img["velocity"], dtype=float) / sc.counts_per_rad
        elif self._prev_q is None:
            qd = np.zeros(self.n)
        else:
            qd = (q - self._prev_q) / self.config.cycle_s
        self._prev_q = q
        self._last_q = q
        torque = img["torque"]
        tau = np.zeros(self.n) if torque is self._unmapped else \
            np.array(torque, dtype=float) * sc.nm_per_permille
        if states is not self._states_checked or self.state is not self._state_checked \
                or self.state is MasterState.STOPPING:
            # the same states in the same master state (ENABLING, RUNNING) decide the same
            self._states_checked, self._state_checked = states, self.state
            self._supervise_states(states, now, qd)
        return CycleFeedback(now, q, qd, tau, states, complete)

    def _supervise_states(self, states: tuple[State402 | None, ...], now: float,
                          qd: np.ndarray) -> None:
        if self.state is MasterState.ENABLING:
            if all(s is State402.OPERATION_ENABLED for s in states):
                self.state = MasterState.RUNNING
        elif self.state is MasterState.RUNNING:
            for slot, s in enumerate(states):
                if s in (State402.FAULT, State402.FAULT_REACTION_ACTIVE):
                    node = self.config.node_ids[slot]
                    if not any(f.node == node for f in self.faults):
                        self._fault(Fault(FaultKind.DRIVE_FAULT, node, now, detail=s.name))
        elif self.state is MasterState.STOPPING and all(
            s not in POWERED_STATES or (s is State402.QUICK_STOP_ACTIVE and abs(qd[slot]) < 1e-3)
            for slot, s in enumerate(states)
        ):
            # at rest judged on the measured joint speed (rad/s): the velocity TPDO in torque
            # mode, the position difference per cycle in position mode (no velocity mapped)
            self.state = MasterState.STOPPED

    def command(self, cmd: ServoCommand | None) -> None:
        """Encode and send this cycle's RPDOs (see :meth:`encode`)."""
        self.transmit(self.prepare(cmd))

    def transmit(self, image: dict) -> None:
        """Send the RPDOs of a process image from :meth:`prepare`: as frames, or handed
        directly to attached drives (:meth:`attach_drives`) when nobody else is on the bus."""
        link = self._direct()
        if link is not None and self._in_range(link, image):
            self._transmit_direct(link, image)
            return
        frames = self._frames(image)
        if self._send_many is not None:
            self._send_many(frames)
            return
        send = self.bus.send
        for frame in frames:
            send(frame)

    def encode(self, cmd: ServoCommand | None) -> list[can.Message | LockstepFrame]:
        """This cycle's RPDO frames: the law's set-points while ENABLING or RUNNING, else the
        measured position with zero torque; the controlword follows the master's state."""
        return self._frames(self.prepare(cmd))

    def prepare(self, cmd: ServoCommand | None) -> dict:
        """This cycle's output process image in bus units (field name → one int per axis):
        what :meth:`encode` packs (see there) and :meth:`transmit` sends."""
        cw = self._cw
        state = self.state
        if state is MasterState.ENABLING:
            sw = self._img["sw"]
            for slot in range(self.n):
                cw[slot] = _enable_step(_decode_state(sw[slot]), cw[slot])
        elif state is MasterState.RUNNING:
            cw[:] = self._cw_enable
        elif state in (MasterState.STOPPING, MasterState.STOPPED):
            cw[:] = self._cw_quick_stop
        else:
            cw[:] = self._cw_disable
        sc = self.scaling
        used = self._tx_fields
        zeros = self._zeros
        counts = torque = velocity = zeros
        if cmd is not None and state in (MasterState.RUNNING, MasterState.ENABLING):
            # While enabling, the law already acts: an axis whose brake opens is held at once.
            try:  # six numbers: Python's round (half to even, as np.rint) beats numpy's calls
                counts, torque, velocity = self._bus_units(cmd, used)
            except (ValueError, OverflowError):  # NaN or inf set-points: numpy's conversion
                counts, torque, velocity = self._bus_units_numpy(cmd, used)
        elif "position" in used:
            counts = np.rint(self._last_q * sc.counts_per_rad).astype(np.int64).tolist()
        return {"cw": cw, "position": counts, "torque": torque, "torque_offset": torque,
                "velocity_offset": velocity}

    def _frames(self, image: dict) -> list[can.Message | LockstepFrame]:
        """The RPDO frames of a process image (:meth:`prepare`)."""
        frames = []
        frame = self._frame
        for g in self._tx_groups:
            # Axis-major interleave of the fields, the order of the joined payloads.
            values = [v for row in zip(*[image[f] for f in g.fields], strict=True) for v in row]
            data = g.codec.pack(*values)
            if g.shared:
                frames.append(frame(g.cob_ids[0], data, g.fd))
                continue
            size = g.size
            for i, cob in enumerate(g.cob_ids):
                frames.append(frame(cob, data[i * size:(i + 1) * size], g.fd))
        return frames

    def _bus_units(self, cmd: ServoCommand, used: frozenset) -> tuple[list, list, list]:
        """Position [increments], torque [‰, INTEGER16-clamped] and velocity offset
        [increments/s] lists of ``cmd`` for the fields the RPDOs map (zeros otherwise)."""
        zeros = self._zeros
        counts = torque = velocity = zeros
        cpr = self._cpr
        if "position" in used:
            counts = [round(x * k) for x, k in zip(cmd.position.tolist(), cpr, strict=True)]
        if "torque" in used or "torque_offset" in used:
            torque = [max(min(round(t * k), 32767), -32768)
                      for t, k in zip(cmd.torque.tolist(), self._ppn, strict=True)]
        if "velocity_offset" in used:
            velocity = [round(v * k)
                        for v, k in zip(cmd.velocity_offset.tolist(), cpr, strict=True)]
        return counts, torque, velocity

    def _bus_units_numpy(self, cmd: ServoCommand, used: frozenset) -> tuple[list, list, list]:
        """:meth:`_bus_units` with numpy's conversions (defined for NaN and inf as well)."""
        sc = self.scaling
        counts = torque = velocity = self._zeros
        if "position" in used:
            counts = np.rint(cmd.position * sc.counts_per_rad).astype(np.int64).tolist()
        if "torque" in used or "torque_offset" in used:
            permille = np.rint(cmd.torque * self._permille_per_nm)
            torque = np.minimum(np.maximum(permille, -32768.0), 32767.0)  # INTEGER16
            torque = torque.astype(np.int64).tolist()
        if "velocity_offset" in used:
            velocity = np.rint(cmd.velocity_offset * sc.counts_per_rad)
            velocity = velocity.astype(np.int64).tolist()
        return counts, torque, velocity

    # ------------------------------------------------------------------ direct exchange

    def attach_drives(self, drives: object) -> None:
        """Exchange the cyclic PDOs directly with in-process drives (a ``drives.DriveSystem``
        on the same lock-step channel): while nobody else is on the channel (no listener, no
        third bus) and the drives' PDOs are as this master configured them, SYNC, TPDOs and
        RPDOs carry their values as Python tuples instead of frames that are built, sent and
        decoded. The frames are still timed and counted on the hub (bus load, time stamps);
        everything else (SDO, NMT, heartbeats, EMCY) stays on the bus as frames. A cycle in
        which a condition fails (a listener, a spy, a silent node, a TPDO to be lost, ...) goes
        frame by frame, with the same result."""
        self._drives = drives
        self._link_version = -1

    def _direct(self) -> _DirectLink | None:
        """The link if this cycle's PDOs may go directly, else None."""
        drives = self._drives
        if drives is None:
            return None
        if drives.direct_version != self._link_version:
            self._link = self._make_link(drives)
            self._link_version = drives.direct_version
        link = self._link
        bus, dbus = self.bus, drives.bus
        # both buses still on the channel and receiving by callback (so the two buses the hub
        # counts are these two), nobody else there, the drives able to
        if link is None or bus._is_shutdown or dbus._is_shutdown \
                or bus._callback is not self._receive or dbus._callback is None \
                or not link.hub.direct_ok(2) or not drives.direct_ready():
            return None
        return link

    def _make_link(self, drives: object) -> _DirectLink | None:
        """Check that frames would reach exactly what the direct exchange hands over (the
        drives' TPDO layouts are this master's, every expected TPDO comes, each RPDO reaches
        the nodes it maps with this master's layout) and precompute the plan; None if not."""
        bus, dbus = self.bus, getattr(drives, "bus", None)
        if not isinstance(bus, LockstepBus) or not isinstance(dbus, LockstepBus) \
                or bus.hub is not dbus.hub or self.threaded or not drives.direct_static:
            return None
        for b in (bus, dbus):
            if b._callback is None or b._filters is not None or b.receive_own_messages:
                return None
        hub = bus.hub
        layout = drives.direct_tpdo_layout()
        index_of = {cob: i for i, (cob, *_rest) in enumerate(layout)}
        if len(index_of) != len(layout) or set(index_of) != set(self._rx):
            return None  # a TPDO the master does not expect, or one it expects missing
        for cob, _size, fmt, _fd in layout:
            if self._rx[cob].codec.format != fmt:
                return None
        rows, restore = [], []
        for group in self._rx_groups:
            cobs = {id(rx): cob for cob, rx in self._rx.items()}
            idx = tuple(index_of[cobs[id(rx)]] for rx in group.rxs)
            rows.append(idx)
            restore.extend(zip(group.rxs, idx, strict=True))
        burst = sorted(layout)  # arbitration order
        tpdo_costs = tuple(hub.frame_cost(cob, size, fd) for cob, size, _f, fd in burst)
        plan, rpdo_costs = [], []
        images = {img.node: img for img in self._images}
        for j, g in enumerate(self._tx_groups):
            for cob in g.cob_ids:
                targets = drives.direct_rpdos.get(cob)
                if not targets:
                    return None
                slots = []
                for node, pdo in targets:
                    img = images.get(node.node_id)
                    if img is None or img.rpdos[j].codec.format != pdo.packer.format:
                        return None
                    slots.append(self._slot[node.node_id])
                expected = set(self._slot.values()) if g.shared else {
                    self._slot[img.node] for img in self._images if img.rpdos[j].cob_id == cob}
                if set(slots) != expected or len(slots) != len(expected):
                    return None
                plan.extend((cob, self.config.node_ids[slot], j, slot) for slot in slots)
                rpdo_costs.append(hub.frame_cost(cob, g.size, g.fd))
        receivers = drives.direct_receivers()
        where = {(cob, node): (j, slot) for cob, node, j, slot in plan}
        if len(where) != len(plan) or sorted(where) != sorted(receivers):
            return None  # an RPDO the master sends reaches a node it did not configure
        plan = [where[r] for r in receivers]
        ranged = tuple(sorted(f for f in self._tx_fields if f in ("position", "velocity_offset")))
        return _DirectLink(hub, (hub.frame_cost(COB_SYNC, 0, False),), tpdo_costs, tuple(rows),
                           tuple(restore), tuple(plan), tuple(rpdo_costs), ranged)

    def _sync_direct(self, link: _DirectLink) -> None:
        """SYNC and the TPDO answers, directly: the drives do their SYNC work (frames they
        send meanwhile, e.g. an EMCY, are delivered afterwards, in order, as on the bus) and
        hand over their TPDO values, whose frames the hub times after the SYNC."""
        hub, drives = link.hub, self._drives
        hub.account(link.sync_cost, sync=True)
        stamp = []

        def answer():
            out = drives.direct_sync()
            stamp.append(hub.account(link.tpdo_costs))  # the burst ends the drives' SYNC work
            return out

        out = hub.deferred(answer)
        self._last_stamp = stamp[0]
        img = self._img
        for group, idx in zip(self._rx_groups, link.tpdo_rows, strict=True):
            cols = list(zip(*[out[i] for i in idx], strict=True))
            for j, name in enumerate(group.fields):
                img[name] = cols[j]
        self._received = self._expected
        self._fed_direct = True
        self._direct_rows = (link, out)

    def _restore_rx(self) -> None:
        """Back to frames: each TPDO's stored payload from the last direct answer (the payload
        a lost TPDO leaves in the decoded image)."""
        link, out = self._direct_rows
        for rx, i in link.restore:
            rx.data = rx.codec.pack(*out[i])
        self._direct_rows = None

    @staticmethod
    def _in_range(link: _DirectLink, image: dict) -> bool:
        """Every INTEGER32 field packable (else the frame path raises, as it always did)."""
        for name in link.ranged:
            values = image[name]
            if min(values) < -2147483648 or max(values) > 2147483647:
                return False
        return True

    def _transmit_direct(self, link: _DirectLink, image: dict) -> None:
        """The RPDOs of ``image`` handed to the drives as the values their frames carry."""
        link.hub.account(link.rpdo_costs)
        # each group's values per axis, as the tuples its frames' receivers unpack
        rows = [list(zip(*[image[f] for f in g.fields], strict=True)) for g in self._tx_groups]
        self._drives.direct_rpdo([rows[j][slot] for j, slot in link.tx_plan])

    # ------------------------------------------------------------------ steady-state blocks
    # (many cycles in one compiled call: controller.servo.block; the drives' run_steady)

    def steady_link(self) -> _DirectLink | None:
        """The direct link if the next cycles may run as a block: RUNNING without a fault, every
        heartbeat producer switched on, the direct exchange possible, one TPDO per axis in slot
        order, and the attached drives steady (``DriveSystem.steady_ready``); else None."""
        if self.state is not MasterState.RUNNING or self.faults or self._hb_queue \
                or self.threaded or len(self._rx_groups) != 1:
            return None
        link = self._direct()
        if link is None or link.tpdo_rows[0] != tuple(range(self.n)) \
                or list(self.config.node_ids) != [nd.node_id for nd in self._drives.nodes]:
            return None
        if not self._drives.steady_ready(self._cw_enable[0]):
            return None
        return link

    def heartbeat_inputs(self) -> tuple[float, float, list, float, int]:
        """This master's heartbeats as the drives plan a block with them
        (``DriveSystem.plan_block``): its period s (0: it sends none), when the next is due
        (NaN: at the next SYNC), each slot's last heartbeat seen (s, NaN: not yet), its
        consumer time-out s, its node id."""
        period = self.heartbeat_period if self.state is not MasterState.INIT else 0.0
        nxt = math.nan if self._hb_next is None else self._hb_next
        return (period, nxt, self.heartbeats.last_seen(), self.heartbeats.consumer_time,
                self.config.master_node)

    def block_costs(self, link: _DirectLink) -> np.ndarray:
        """(frames, 2): duration s and bits of the frames of a block's cycles, in the order
        ``DriveSystem.run_steady`` takes them (SYNC, TPDOs, RPDOs, this master's heartbeat,
        each node's heartbeat); made once per link."""
        cached = self._block_costs
        if cached is not None and cached[0] is link:
            return cached[1]
        hub = link.hub
        costs = np.array([*link.sync_cost, *link.tpdo_costs, *link.rpdo_costs,
                          hub.frame_cost(0x700 + (self.config.master_node & 0x7F), 1, False),
                          *[hub.frame_cost(0x700 + nid, 1, False)
                            for nid in self.config.node_ids]], dtype=float)
        self._block_costs = (link, costs)
        return costs

    def steady_sent(self, position: np.ndarray, torque: np.ndarray | None = None,
                    velocity: np.ndarray | None = None) -> tuple[dict, int]:
        """The RPDO values of a block of cycles in RUNNING, as :meth:`prepare` and the direct
        transmit hand them over: object key → (k, n) ints, from the commands' ``position`` rad,
        ``torque`` N·m and ``velocity`` rad/s offsets ((k, n) each; None: zeros), and how many
        leading rows the frames could carry (finite, INTEGER32 fields in range)."""
        cpr = self.scaling.counts_per_rad
        k = len(position)
        used = self._tx_fields
        zeros = np.zeros((k, self.n), dtype=np.int64)
        fields = {"cw": np.full((k, self.n), self._cw_enable[0], dtype=np.int64)}
        good = k
        if "position" in used:
            fields["position"], good = _counts(np.rint(position * cpr), good)
        if torque is not None and ("torque" in used or "torque_offset" in used):
            raw = np.rint(torque * self._permille_per_nm)
            if not np.isfinite(raw).all():
                rows = np.isfinite(raw).all(axis=1)
                good = min(good, int(np.argmin(rows)))
                raw = np.where(np.isfinite(raw), raw, 0)
            tq = np.minimum(np.maximum(raw, -32768.0), 32767.0)
            fields["torque"] = fields["torque_offset"] = tq.astype(np.int64)
        if velocity is not None and "velocity_offset" in used:
            fields["velocity_offset"], good = _counts(np.rint(velocity * cpr), good)
        sent = {key: fields.get(name, zeros) for name, key in self._rpdo_keys.items()}
        return sent, good

    def steady_key(self, field: str) -> tuple[int, int]:
        """The object (index, sub) the RPDO field ``field`` (``"torque"``, ...) maps."""
        for layout in self._images[0].rpdos:
            for e in layout.entries:
                if e.name == field:
                    return int(e.index), e.sub
        raise KeyError(field)

    def steady_commit(self, link: _DirectLink, done: int, sync_times: np.ndarray,
                      positions: np.ndarray, velocities: np.ndarray, torques: np.ndarray,
                      answer: list, stamp: float, beats: list, master_next: float,
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Leave the master as ``done`` cycles of :meth:`sync` / :meth:`feedback` /
        :meth:`command` would have (a block of the drives' ``run_steady``): TPDO values per cycle
        ``positions``, ``velocities`` [increments, increments/s], ``torques`` [‰] ((done, n)),
        the drives' last ``answer`` (``direct_sync``'s form), the hub ``stamp`` of the last frame
        received, ``beats`` (node, s) the last heartbeat received of each node that sent one,
        ``master_next`` s when this master's next heartbeat is due (``DriveSystem.plan_block``
        after the last cycle). Returns the decoded feedback of
        every cycle: q rad, q̇ rad/s, τ N·m ((done, n) each), as :meth:`feedback` gives it."""
        self.cycle += done
        self._received = self._expected
        self._fed_direct = True
        self._direct_rows = (link, answer)
        img = self._img
        for group, idx in zip(self._rx_groups, link.tpdo_rows, strict=True):
            cols = list(zip(*[answer[i] for i in idx], strict=True))
            for j, name in enumerate(group.fields):
                img[name] = cols[j]
        self._last_stamp = stamp
        if self.heartbeat_period > 0 and self.state is not MasterState.INIT:
            self._hb_next = master_next
        if beats:
            self.heartbeats.beat_many(beats, int(NmtState.OPERATIONAL))
        sc = self.scaling
        q = positions / sc.counts_per_rad
        if self.config.torque_mode:
            qd = velocities / sc.counts_per_rad
        else:
            # (each cycle's (q - previous q) / period, as feedback() computes it)
            qd = np.empty_like(q)
            qd[1:] = (q[1:] - q[:-1]) / self.config.cycle_s
            qd[0] = 0.0 if self._prev_q is None else (q[0] - self._prev_q) / self.config.cycle_s
        tau = np.zeros_like(q) if img["torque"] is self._unmapped else \
            torques * sc.nm_per_permille
        self._prev_q = q[-1].copy()
        self._last_q = self._prev_q
        sw = img["sw"]
        if sw != self._sw_seen:
            self._states_seen = tuple(map(_decode_state, sw))
            self._sw_seen = sw
        self._states_checked, self._state_checked = self._states_seen, self.state
        return q, qd, tau

    # ------------------------------------------------------------------ end

    @property
    def heartbeats_pending(self) -> int:
        """Nodes whose heartbeat producer is still to be switched on (one per cycle)."""
        return len(self._hb_queue)

    @property
    def running(self) -> bool:
        """Every axis enabled and no fault."""
        return self.state is MasterState.RUNNING

    def fault_report(self) -> str:
        """One line per fault, in detection order (empty if none)."""
        return "\n".join(f.describe() for f in self.faults)

    def close(self) -> None:
        """Detach from the bus (stop the Notifier in threaded mode)."""
        if self._notifier is not None:
            self._notifier.stop()
            self._notifier = None
        elif hasattr(self.bus, "set_receive_callback"):
            self.bus.set_receive_callback(None)


_decode_state = functools.lru_cache(maxsize=1024)(decode_state)


def _counts(raw: np.ndarray, good: int) -> tuple[np.ndarray, int]:
    """INTEGER32 increments of the rounded values ``raw`` (k, n) (0 where not finite) and the
    leading rows, at most ``good``, in which all are finite and in range."""
    if np.abs(raw).max() <= 2147483647:  # (the usual case; False with a NaN as well)
        return raw.astype(np.int64), good
    rows = (np.abs(raw) <= 2147483647).all(axis=1)  # (False for NaN and inf)
    if not rows.all():
        good = min(good, int(np.argmin(rows)))
    return np.where(np.isfinite(raw), raw, 0).astype(np.int64), good


def _message(cob_id: int, data: bytes, fd: bool) -> can.Message:
    """A python-can message of a standard-id frame (FD with bit-rate switch when ``fd``)."""
    return can.Message(arbitration_id=cob_id, data=data, is_extended_id=False, is_fd=fd,
                       bitrate_switch=fd)


def _repeat(codec: struct.Struct, n: int) -> struct.Struct:
    """The struct of ``n`` payloads of ``codec`` back to back (pad bytes kept)."""
    return struct.Struct("<" + codec.format.lstrip("<") * n)


def _enable_step(state: State402 | None, cw: int) -> int:
    """The controlword that moves an axis in ``state`` one step towards OPERATION ENABLED."""
    if state is State402.FAULT:
        # Fault reset needs a rising edge of bit 7: alternate 0x80 / 0x00.
        return 0 if cw & Controlword.FAULT_RESET else int(Controlword.FAULT_RESET)
    if state in (State402.SWITCH_ON_DISABLED, State402.NOT_READY_TO_SWITCH_ON, None):
        return int(Controlword.SHUTDOWN)
    if state is State402.QUICK_STOP_ACTIVE:
        return int(Controlword.DISABLE_VOLTAGE)
    return int(Controlword.ENABLE_OPERATION)  # RTSO, SO (3+4) and OE (hold)


def _interpolation_period(cycle_s: float) -> tuple[int, int]:
    """0x60C2 (value U8, index I8) with value·10^index = ``cycle_s``, the coarsest exact index."""
    for index in (-3, -4, -5, -6):
        value = cycle_s / 10.0**index
        if abs(value - round(value)) < 1e-9 and round(value) <= 255:
            return round(value), index
    raise ConfigurationError(f"cycle {cycle_s} s has no 0x60C2 representation")


def _abort_name(code: int) -> str:
    try:
        return f"{SdoAbortCode(code).name.lower().replace('_', ' ')} (0x{code:08X})"
    except ValueError:
        return f"abort 0x{code:08X}"
