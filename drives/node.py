"""One emulated CiA 402 drive node: object values, NMT, SDO server, PDOs, power state machine,
supervision and EMCY. The numeric inner loops of all axes live in :class:`drives.motor.ServoLoops`
(index ``axis``); the node turns bus objects into loop set-points and back.
"""

from __future__ import annotations

import functools
import math
import struct
from typing import TYPE_CHECKING

from vrc.drives.axis import AxisParams
from vrc.drives.cia402 import (
    PDO_NOT_VALID,
    POWERED_STATES,
    STATE_BITS,
    SW,
    TRANSITIONS,
    Command,
    EmcyCode,
    NmtCommand,
    NmtState,
    SdoAbortCode,
    State402,
    cob_heartbeat,
    decode_command,
    error_register_for,
)
from vrc.drives.eds import SUPPORTED_MODES, load_od
from vrc.drives.errors import ConfigurationError
from vrc.drives.pdo import DUMMY_INDICES, FORMATS, SIZES, Pdo, compile_pdo, decode_entry, pdo_index
from vrc.drives.sdo import SdoAbort, SdoServer

if TYPE_CHECKING:
    from vrc.drives.system import DriveSystem

A = SdoAbortCode
_EMCY = struct.Struct("<HB5s")
_SUPPORTED = frozenset({0, *map(int, SUPPORTED_MODES)})
# Objects whose value is computed from the axis state when read.
DYNAMIC = frozenset(
    (i, 0) for i in (0x6041, 0x6061, 0x6062, 0x6063, 0x6064, 0x606C, 0x6074, 0x6077, 0x60F4)
)
# statusword bits as plain ints (IntFlag arithmetic is slow on the per-SYNC path)
_STATE_BITS = {state: int(bits) for state, bits in STATE_BITS.items()}
_SW_REMOTE = int(SW.REMOTE)
_SW_FOLLOWS = int(SW.FOLLOWS_COMMAND)
_SW_FOLLOWING_ERROR = int(SW.FOLLOWING_ERROR)
_SW_TARGET_REACHED = int(SW.TARGET_REACHED)
_SW_INTERNAL_LIMIT = int(SW.INTERNAL_LIMIT)
_OE = State402.OPERATION_ENABLED
_TARGET_WINDOW = (0x6067, 0)
_TARGET, _OFFSET, _LIMIT_LO, _LIMIT_HI = (0x607A, 0), (0x60B0, 0), (0x607D, 1), (0x607D, 2)
_VALID_TPDO_TYPES = frozenset(range(241)) | {252, 253, 254, 255}
_VALID_RPDO_TYPES = frozenset(range(241)) | {254, 255}


def _restricted(cob: int) -> bool:
    """CiA 301 restricted 11-bit COB-IDs, which a PDO may not use."""
    return (
        cob <= 0x07F
        or 0x101 <= cob <= 0x180
        or 0x581 <= cob <= 0x5FF
        or 0x601 <= cob <= 0x67F
        or 0x6E0 <= cob <= 0x6FF
        or cob >= 0x701
    )


def _tpdo_needs(tpdos: list[Pdo]) -> frozenset:
    """The computed objects the SYNC path must refresh for ``tpdos`` besides statusword and
    position actual."""
    return frozenset(key for p in tpdos if p.valid for key in p.keys
                     if key in DYNAMIC and key not in ((0x6041, 0), (0x6064, 0)))


def _pristine(pdo: Pdo) -> bool:
    """``pdo`` holds the runtime state a fresh compile gives it (a TPDO's ``drop`` is kept)."""
    return pdo.sync_count == 0 and pdo.last_data is None and pdo.last_sent == -1e9 \
        and pdo.pending is None and (pdo.tpdo or pdo.drop == 0)


@functools.lru_cache(maxsize=128)
def _entries(node_id: int) -> tuple:
    """Node ``node_id``'s object dictionary, its entries (index, sub) → variable, and the EDS
    defaults (0 where none) of the communication objects (below 0x2000) and of the others."""
    od = load_od(node_id)
    meta = {}
    for obj in od.values():
        if hasattr(obj, "subindices"):
            for sub, var in obj.subindices.items():
                meta[(obj.index, sub)] = var
        else:
            meta[(obj.index, 0)] = obj
    defaults = {key: var.default if var.default is not None else 0 for key, var in meta.items()}
    return (od, meta, {k: v for k, v in defaults.items() if k[0] < 0x2000},
            {k: v for k, v in defaults.items() if k[0] >= 0x2000})


class DriveNode:
    """A CiA 402 servo drive with node id ``node_id`` driving axis ``axis`` of ``system``."""

    def __init__(
        self, system: DriveSystem, axis: int, node_id: int, params: AxisParams, can_fd: bool
    ) -> None:
        if not 1 <= node_id <= 127:
            raise ConfigurationError(f"node id must be 1..127, got {node_id}")
        self.system = system
        self.loops = system.loops
        self.i = axis
        self.node_id = node_id
        self.params = params
        self.can_fd = can_fd
        self.max_pdo_bits = 512 if can_fd else 64
        # (shared by the nodes with this id: read only)
        self.od, self.meta, self._comm_defaults, self._app_defaults = _entries(node_id)
        self.sdo = SdoServer(self)
        self.values: dict[tuple[int, int], object] = {}
        self.nmt_state = NmtState.BOOTUP
        self.state = State402.NOT_READY_TO_SWITCH_ON
        self.alive = True
        self.heartbeat_enabled = True
        self.persistent_fault = False
        self.fault_reason = ""
        self._tpdos: list[Pdo] = []
        self._tpdo_needs: frozenset = frozenset()
        self._rpdos: list[Pdo] = []
        # PDOs (tpdo, number) whose parameters were written since they were compiled: compiled
        # again when next read (the SDO configuration writes about 30 parameters per node)
        self._stale_pdos: set[tuple[bool, int]] = set()
        self.prev_cw = 0
        self._cw_memo: tuple | None = None
        self.rated = params.rated_torque  # motor N·m per 1000 ‰
        self.hb_period = 0.0
        self.hb_next = 0.0
        self.consumers: list[list] = []  # [node, timeout_s, last_seen or None]
        self.pos_clamped = False
        self.stop_started = 0.0  # s, when the present stop ramp began
        self.rpdo_length_errors: dict[int, EmcyCode] = {}  # RPDO number -> signalled EMCY

    # ------------------------------------------------------------------ object values
    def reset_application(self) -> None:
        """Power-on values: EDS defaults plus this axis' physical parameters (like a DCF)."""
        self.reset_communication(send_bootup=False)
        self.values.update(self._app_defaults)
        p = self.params
        kc = p.counts_per_rad
        peak_pm = round(p.peak_torque / p.rated_torque * 1000)
        gear = p.gear_fraction()
        v = self.values
        v[(0x6076, 0)] = round(p.rated_torque * 1000)
        v[(0x6072, 0)] = v[(0x60E0, 0)] = v[(0x60E1, 0)] = peak_pm
        v[(0x607D, 1)] = math.floor(p.q_min * kc)
        v[(0x607D, 2)] = math.ceil(p.q_max * kc)
        v[(0x6065, 0)] = round(p.following_error_window * kc)
        v[(0x6066, 0)] = p.following_error_timeout_ms
        v[(0x608F, 1)] = p.encoder_counts
        v[(0x6091, 1)], v[(0x6091, 2)] = gear.numerator, gear.denominator
        v[(0x6080, 0)] = round(p.max_motor_speed * 60 / (2 * math.pi))
        v[(0x6085, 0)] = min(round(p.decel / (2 * math.pi) * p.encoder_counts), 2**32 - 1)
        self.rated = p.rated_torque
        lp = self.loops
        i = self.i
        lp.mode[i] = 0
        lp.active[i] = lp.powered[i] = lp.stopping[i] = False
        lp.t_target[i] = lp.t_off[i] = lp.v_target[i] = lp.v_off[i] = 0.0
        lp.fe_tripped[i] = False
        for index in (0x6072, 0x6065, 0x6066, 0x60C2, 0x607D):
            self._after_write(index, 0 if index != 0x60C2 else 1)
        self.state = State402.NOT_READY_TO_SWITCH_ON
        self.prev_cw = 0
        self._cw_memo = None
        self.persistent_fault = False
        self._enter(State402.SWITCH_ON_DISABLED)  # transitions 0 and 1 (automatic)

    def reset_communication(self, send_bootup: bool = True) -> None:
        """Communication objects 0x1000-0x1FFF back to the EDS defaults; re-compile PDOs."""
        self.values.update(self._comm_defaults)
        self.hb_period = 0.0
        self.consumers = []
        self.rpdo_length_errors = {}
        self.compile_pdos()
        if send_bootup:
            self.boot()

    def boot(self) -> None:
        """Send the boot-up message and enter PRE-OPERATIONAL."""
        self.nmt_state = NmtState.BOOTUP
        self.system.send(cob_heartbeat(self.node_id), b"\x00", self)
        self.nmt_state = NmtState.PRE_OPERATIONAL

    @property
    def tpdos(self) -> list[Pdo]:
        """TPDOs 1..4 compiled from their parameter objects (0x1800.., 0x1A00..)."""
        if self._stale_pdos:
            self._compile_stale()
        return self._tpdos

    @property
    def rpdos(self) -> list[Pdo]:
        """RPDOs 1..4 compiled from their parameter objects (0x1400.., 0x1600..)."""
        if self._stale_pdos:
            self._compile_stale()
        return self._rpdos

    @property
    def tpdo_needs(self) -> frozenset:
        """The computed objects the SYNC path refreshes for the valid TPDOs besides statusword
        and position actual."""
        if self._stale_pdos:
            self._compile_stale()
        return self._tpdo_needs

    def compile_pdos(self) -> None:
        """Rebuild all PDOs from their parameter objects."""
        values = self.values

        def value(index: int, sub: int) -> int:
            return values[(index, sub)]

        self._stale_pdos.clear()
        self._rpdos = [compile_pdo(k, False, value, self._dtype) for k in (1, 2, 3, 4)]
        old = {p.number: p for p in self._tpdos}
        self._tpdos = [compile_pdo(k, True, value, self._dtype) for k in (1, 2, 3, 4)]
        for p in self._tpdos:
            if p.number in old:
                p.drop = old[p.number].drop
        self._tpdo_needs = _tpdo_needs(self._tpdos)
        self.system.rebuild_dispatch()

    def _recompile_pdo(self, tpdo: bool, number: int) -> None:
        """A write to PDO ``number``'s parameters: the PDO is compiled again when next read
        (:meth:`_compile_stale`) and the system's dispatch derived again before its next use.
        Nothing reads a PDO in between (every reader goes through :attr:`tpdos` /
        :attr:`rpdos`, the system's links through its own staleness check), so the many
        writes of a re-mapping cost one compile, not one per write."""
        self._stale_pdos.add((tpdo, number))
        self.system.rebuild_dispatch()

    def _compile_stale(self) -> None:
        """The PDOs written since compiled, rebuilt with what recompiling each one after its
        write would have left (and :meth:`compile_pdos` leaves): when every other PDO is
        pristine (unused since compiled, so that a recompile would give it the same state)
        only the written ones, else all of them."""
        stale = self._stale_pdos
        others = [p for p in self._rpdos + self._tpdos if (p.tpdo, p.number) not in stale]
        if not all(_pristine(p) for p in others):
            self.compile_pdos()
            return
        values = self.values

        def value(index: int, sub: int) -> int:
            return values[(index, sub)]

        tpdos, rpdos = list(self._tpdos), list(self._rpdos)
        for tpdo, number in stale:
            new = compile_pdo(number, tpdo, value, self._dtype)
            if tpdo:
                new.drop = tpdos[number - 1].drop
                tpdos[number - 1] = new
            else:
                rpdos[number - 1] = new
        stale.clear()
        self._tpdos, self._rpdos = tpdos, rpdos
        self._tpdo_needs = _tpdo_needs(tpdos)

    def _dtype(self, index: int, sub: int) -> int:
        return self.meta[(index, sub)].data_type

    # ------------------------------------------------------------------ SDO object access
    def _var(self, index: int, sub: int):
        var = self.meta.get((index, sub))
        if var is None:
            if any(k[0] == index for k in self.meta):
                raise SdoAbort(A.NO_SUBINDEX)
            raise SdoAbort(A.NO_OBJECT)
        return var

    def sdo_read(self, index: int, sub: int) -> bytes:
        """Encoded value of index:sub (raises SdoAbort)."""
        var = self._var(index, sub)
        if var.access_type == "wo":
            raise SdoAbort(A.WRITE_ONLY)
        if (index, sub) in DYNAMIC:
            self.system.refresh_node(self)
        value = self.values[(index, sub)]
        if isinstance(value, str):
            return value.encode("ascii")
        return struct.pack("<" + FORMATS[var.data_type], value)

    def sdo_write(self, index: int, sub: int, data: bytes, size_known: bool) -> None:
        """Decode, validate and store index:sub (raises SdoAbort)."""
        var = self._var(index, sub)
        if var.access_type in ("ro", "const"):
            raise SdoAbort(A.READ_ONLY)
        fmt = FORMATS.get(var.data_type)
        if fmt is None:
            raise SdoAbort(A.UNSUPPORTED_ACCESS)
        size = SIZES[var.data_type] // 8
        if len(data) != size:
            if size_known or len(data) < size:
                raise SdoAbort(A.LENGTH_TOO_HIGH if len(data) > size else A.LENGTH_TOO_LOW)
            data = data[:size]  # expedited without size indication carries 4 bytes
        (value,) = struct.unpack("<" + fmt, data)
        self.write(index, sub, value)

    def write(self, index: int, sub: int, value: int) -> None:
        """Validate and store a value (SDO or PDO), then apply its side effects."""
        var = self.meta[(index, sub)]
        if (var.min is not None and value < var.min) or (var.max is not None and value > var.max):
            raise SdoAbort(A.VALUE_RANGE)
        pdo = pdo_index(index)
        if pdo is not None:
            self._validate_pdo_write(pdo, index, sub, value)
        elif index == 0x6060 and value not in _SUPPORTED:
            raise SdoAbort(A.VALUE_RANGE)
        self.values[(index, sub)] = value
        self._after_write(index, sub)

    def _validate_pdo_write(self, pdo: tuple[bool, bool, int], index: int, sub: int, value: int):
        tpdo, mapping, number = pdo
        comm = (0x1800 if tpdo else 0x1400) + number - 1
        valid = not self.values[(comm, 1)] & PDO_NOT_VALID
        if not mapping:
            if sub == 1:
                old = self.values[(comm, 1)]
                if valid and not value & PDO_NOT_VALID and (old ^ value) & 0x3FFFFFFF:
                    raise SdoAbort(A.VALUE_RANGE)  # change the id only while invalid
                if not value & (1 << 29) and _restricted(value & 0x7FF):
                    raise SdoAbort(A.VALUE_RANGE)  # CiA 301 restricted COB-IDs (NMT, SDO, ...)
                if not value & PDO_NOT_VALID:
                    self._check_mapping(tpdo, (0x1A00 if tpdo else 0x1600) + number - 1)
            elif sub == 2 and value not in (_VALID_TPDO_TYPES if tpdo else _VALID_RPDO_TYPES):
                raise SdoAbort(A.VALUE_RANGE)
            return
        if valid:
            raise SdoAbort(A.UNSUPPORTED_ACCESS)  # mapping changes need the PDO invalid
        if sub == 0:
            if value:
                bits = 0
                for k in range(1, value + 1):
                    bits += self._check_entry(tpdo, self.values[(index, k)])
                if bits > self.max_pdo_bits:
                    raise SdoAbort(A.PDO_LENGTH_EXCEEDED)
            return
        if self.values[(index, 0)] != 0:
            raise SdoAbort(A.UNSUPPORTED_ACCESS)  # entries only while sub 0 = 0
        if value:
            self._check_entry(tpdo, value)

    def _check_mapping(self, tpdo: bool, mapping: int) -> None:
        bits = sum(
            self._check_entry(tpdo, self.values[(mapping, k)])
            for k in range(1, self.values[(mapping, 0)] + 1)
        )
        if bits > self.max_pdo_bits:
            raise SdoAbort(A.PDO_LENGTH_EXCEEDED)

    def _check_entry(self, tpdo: bool, entry: int) -> int:
        index, sub, bits = decode_entry(entry)
        if index in DUMMY_INDICES and sub == 0 and not tpdo:
            if bits != SIZES[index]:
                raise SdoAbort(A.INCOMPATIBLE_PARAMETER)
            return bits
        var = self.meta.get((index, sub))
        if var is None:
            raise SdoAbort(A.NO_OBJECT)
        if not var.pdo_mappable or (not tpdo and var.access_type in ("ro", "const")):
            raise SdoAbort(A.NOT_MAPPABLE)
        if bits != SIZES.get(var.data_type):
            raise SdoAbort(A.INCOMPATIBLE_PARAMETER)
        return bits

    # ------------------------------------------------------------------ side effects
    def _after_write(self, index: int, sub: int) -> None:
        self.system.objects_version += 1  # (the block path's cached configuration is stale)
        v = self.values
        lp = self.loops
        i = self.i
        if index == 0x6040:
            self.apply_controlword(v[(0x6040, 0)])
        elif index == 0x607A or index == 0x60B0:
            self.new_position_target()
        elif index == 0x607D:
            lo, hi = v[(0x607D, 1)], v[(0x607D, 2)]
            lp.pos_lo[i], lp.pos_hi[i] = (lo, hi) if lo < hi else (-math.inf, math.inf)
        elif index == 0x60FF:
            lp.v_target[i] = v[(0x60FF, 0)] * lp.cm[i]
        elif index == 0x60B1:
            lp.v_off[i] = v[(0x60B1, 0)] * lp.cm[i]
        elif index == 0x6071:
            lp.t_target[i] = v[(0x6071, 0)] * self.rated / 1000.0
        elif index == 0x60B2:
            lp.t_off[i] = v[(0x60B2, 0)] * self.rated / 1000.0
        elif index in (0x6072, 0x60E0, 0x60E1, 0x6076):
            self.rated = v[(0x6076, 0)] / 1000.0
            mx = v[(0x6072, 0)]
            lp.lim_pos[i] = min(mx, v[(0x60E0, 0)]) * self.rated / 1000.0
            lp.lim_neg[i] = min(mx, v[(0x60E1, 0)]) * self.rated / 1000.0
            lp.lim_pos[i] = min(lp.lim_pos[i], lp.peak[i])
            lp.lim_neg[i] = min(lp.lim_neg[i], lp.peak[i])
        elif index == 0x6060:
            self._set_mode(v[(0x6060, 0)])
        elif index == 0x6065:
            w = v[(0x6065, 0)]
            lp.fe_window[i] = math.inf if w == 0xFFFFFFFF else float(w)
        elif index == 0x6066:
            lp.fe_timeout[i] = v[(0x6066, 0)] / 1000.0
        elif index == 0x60C2:
            period = v[(0x60C2, 1)] * 10.0 ** v[(0x60C2, 2)]
            lp.t_ip[i] = period
        elif index == 0x1017:
            self.hb_period = v[(0x1017, 0)] / 1000.0
            self.hb_next = self.system.time + self.hb_period
        elif index == 0x1016:
            self.consumers = []
            for k in range(1, v[(0x1016, 0)] + 1):
                entry = v[(0x1016, k)]
                node, ms = (entry >> 16) & 0x7F, entry & 0xFFFF
                if node and ms:
                    self.consumers.append([node, ms / 1000.0, None])
            self.system.rebuild_dispatch()
        elif index == 0x1005:  # the SYNC COB-ID: the dispatch of SYNC frames changes
            self.system.rebuild_dispatch()
        elif index == 0x1003 and sub == 0:
            for k in range(1, 9):
                v[(0x1003, k)] = 0
        elif (pdo := pdo_index(index)) is not None:
            self._recompile_pdo(pdo[0], pdo[2])

    def new_position_target(self) -> None:
        """0x607A or 0x60B0 was written: clamp to the software limits, start a new
        interpolation interval towards it."""
        v = self.values
        target = v[_TARGET] + v[_OFFSET]
        lo, hi = v[_LIMIT_LO], v[_LIMIT_HI]
        self.pos_clamped = False
        if lo < hi and not lo <= target <= hi:
            target = min(max(target, lo), hi)
            self.pos_clamped = True
        lp = self.loops
        i = self.i
        lp.p_prev[i] = lp.p_dem[i]  # lp.latch(i)
        lp.t_since[i] = 0.0
        lp.p_target[i] = target

    def _set_mode(self, mode: int) -> None:
        lp = self.loops
        i = self.i
        self.values[(0x6061, 0)] = mode
        if lp.mode[i] != mode:
            lp.mode[i] = mode
            lp.hold_here(i, lp.enc[i])
            lp.reconfigure()

    # ------------------------------------------------------------------ CiA 402 state machine
    def apply_controlword(self, cw: int) -> None:
        """Evaluate a controlword that just took effect (SDO write or RPDO latched at SYNC)."""
        memo = (self.state, cw, self.prev_cw)
        if memo == self._cw_memo:
            return  # same inputs as the last evaluation, which changed nothing
        cmd = decode_command(cw, self.prev_cw)
        self.prev_cw = cw
        self._cw_memo = memo
        if cmd is Command.NONE:
            return
        target = TRANSITIONS.get((self.state, cmd))
        if target is None:
            return
        new, _transition = target
        if (
            self.state is State402.QUICK_STOP_ACTIVE
            and new is State402.OPERATION_ENABLED
            and self.values[(0x605A, 0)] not in (5, 6, 7, 8)
        ):
            return  # transition 16 only with quick-stop options 5..8
        if self.state is State402.FAULT and self.persistent_fault:
            return
        self._enter(new)

    def _enter(self, state: State402) -> None:
        lp = self.loops
        i = self.i
        previous = self.state
        self.state = state
        if state is State402.OPERATION_ENABLED:
            lp.powered[i] = lp.active[i] = True
            lp.stopping[i] = False
            if previous is not State402.QUICK_STOP_ACTIVE:
                lp.tau_m[i] = 0.0
            lp.hold_here(i, lp.enc[i])
        elif state in (State402.QUICK_STOP_ACTIVE, State402.FAULT_REACTION_ACTIVE):
            option = self.values[(0x605A if state is State402.QUICK_STOP_ACTIVE else 0x605E, 0)]
            if option == 0 or not lp.powered[i]:
                # disable drive function: torque off at once, the brake closes
                lp.powered[i] = lp.active[i] = lp.stopping[i] = False
                lp.reconfigure()
                if state is State402.QUICK_STOP_ACTIVE:
                    self.state = State402.SWITCH_ON_DISABLED
                else:
                    self.state = State402.FAULT
                return
            lp.active[i] = False
            lp.stopping[i] = True
            lp.integ[i] = 0.0
            self.stop_started = self.system.time
            # current-limit options stop at once; ramps start from the present speed
            w = self.system.plant.qd[i] * lp.gear[i]
            lp.stop_ref[i] = 0.0 if option in (3, 7) else w
        else:
            if previous is State402.FAULT:
                self._clear_fault()
            lp.powered[i] = lp.active[i] = lp.stopping[i] = False
        lp.reconfigure()

    def stop_complete(self) -> None:
        """Called when the quick-stop / fault-reaction ramp reached standstill."""
        lp = self.loops
        i = self.i
        if self.state is State402.FAULT_REACTION_ACTIVE:
            self.state = State402.FAULT
            lp.powered[i] = lp.stopping[i] = False
        elif self.state is State402.QUICK_STOP_ACTIVE:
            if self.values[(0x605A, 0)] in (5, 6, 7, 8):
                return  # stay in quick stop active, holding zero speed
            self.state = State402.SWITCH_ON_DISABLED
            lp.powered[i] = lp.stopping[i] = False
        lp.reconfigure()

    def fault(self, code: EmcyCode, reason: str = "", persistent: bool = False) -> None:
        """Enter FAULT REACTION ACTIVE with EMCY ``code`` (ignored if already faulted)."""
        if self.state in (State402.FAULT, State402.FAULT_REACTION_ACTIVE):
            return
        self.persistent_fault = persistent
        self.fault_reason = reason or code.name
        reg = int(error_register_for(code))
        v = self.values
        v[(0x603F, 0)] = int(code)
        v[(0x1001, 0)] = reg
        for k in range(8, 1, -1):
            v[(0x1003, k)] = v[(0x1003, k - 1)]
        v[(0x1003, 1)] = int(code)
        v[(0x1003, 0)] = min(v[(0x1003, 0)] + 1, 8)
        self.send_emcy(int(code), reg)
        self.loops.fe_tripped[self.i] = False
        self._enter(State402.FAULT_REACTION_ACTIVE)

    def _clear_fault(self) -> None:
        v = self.values
        v[(0x603F, 0)] = 0
        v[(0x1001, 0)] = 0
        self.fault_reason = ""
        self.send_emcy(int(EmcyCode.ERROR_RESET), 0)

    def send_emcy(self, code: int, reg: int) -> None:
        """Send an EMCY frame (in PRE-OPERATIONAL and OPERATIONAL, if 0x1014 is valid)."""
        cob = self.values[(0x1014, 0)]
        if cob & PDO_NOT_VALID or self.nmt_state not in (
            NmtState.PRE_OPERATIONAL,
            NmtState.OPERATIONAL,
        ):
            return
        self.system.send(cob & 0x7FF, _EMCY.pack(code, reg, b"\0" * 5), self)

    def statusword(self) -> int:
        """0x6041 from the state and the axis flags."""
        lp = self.loops
        i = self.i
        return self.statusword_of(abs(lp.p_dem[i] - lp.enc[i]), lp.saturated[i])

    def statusword_of(self, fe: float, saturated: float) -> int:
        """0x6041 given this axis' following error |demand − actual| ``fe`` [increments] and
        its torque-saturation flag (the system computes both for all axes at once)."""
        state = self.state
        sw = _STATE_BITS[state] | _SW_REMOTE
        if state is _OE:
            lp = self.loops
            i = self.i
            mode = lp.mode[i]
            if mode in (8, 9, 10):
                sw |= _SW_FOLLOWS
            if mode == 8:
                if fe > lp.fe_window[i]:
                    sw |= _SW_FOLLOWING_ERROR
                if fe <= self.values[_TARGET_WINDOW]:
                    sw |= _SW_TARGET_REACHED
            if saturated or self.pos_clamped:
                sw |= _SW_INTERNAL_LIMIT
        elif state is State402.QUICK_STOP_ACTIVE and not self.loops.stopping[self.i]:
            sw |= _SW_TARGET_REACHED
        return sw

    @property
    def powered(self) -> bool:
        """The power stage produces torque (brake open)."""
        return self.state in POWERED_STATES and bool(self.loops.powered[self.i])

    # ------------------------------------------------------------------ NMT / heartbeat
    def nmt(self, command: int) -> None:
        """Execute an NMT command addressed to this node."""
        if command == NmtCommand.START:
            self.nmt_state = NmtState.OPERATIONAL
        elif command == NmtCommand.STOP:
            self.nmt_state = NmtState.STOPPED
        elif command == NmtCommand.ENTER_PRE_OPERATIONAL:
            self.nmt_state = NmtState.PRE_OPERATIONAL
        elif command == NmtCommand.RESET_NODE:
            self.reset_application()
            self.boot()
        elif command == NmtCommand.RESET_COMMUNICATION:
            self.reset_communication()

    def heartbeat_seen(self, node: int, now: float) -> None:
        """A heartbeat of ``node`` arrived (heartbeat consumer)."""
        for entry in self.consumers:
            if entry[0] == node:
                entry[2] = now

    def check_heartbeats(self, now: float) -> None:
        """Produce due heartbeats; fault on a consumer timeout."""
        if self.hb_period > 0 and now + 1e-12 >= self.hb_next:
            if self.heartbeat_enabled:
                self.system.send(cob_heartbeat(self.node_id), bytes([self.nmt_state]), self)
            while self.hb_next <= now + 1e-12:
                self.hb_next += self.hb_period
        for entry in self.consumers:
            node, timeout, last = entry
            if last is not None and now - last > timeout + 1e-12:
                entry[2] = None  # one error per loss; re-armed by the next heartbeat
                self.fault(EmcyCode.HEARTBEAT, f"heartbeat of node {node} lost")
