"""The drive's electronic data sheet (CiA 306 EDS): object table, writer and cached loader.

The shipped file ``drives/cia402_servo.eds`` is generated from :data:`OBJECTS` by
``python -m vrc.drives.eds`` through ``canopen.export_od`` (a test checks the two agree).
Axis-specific values (rated torque, encoder resolution, limits) are not in the generic EDS;
each node sets them at power-on like a DCF, and :func:`write_eds` with a node's values writes
the per-node file (`vrc drives --eds-out`).
"""

from __future__ import annotations

import functools
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import canopen
from vrc.drives.cia402 import PDO_NOT_VALID, OpMode, supported_modes_bits

EDS_PATH = Path(__file__).with_name("cia402_servo.eds")

# CiA 301 data type codes
BOOLEAN, I8, I16, I32, U8, U16, U32, VSTR = 0x1, 0x2, 0x3, 0x4, 0x5, 0x6, 0x7, 0x9
SUPPORTED_MODES = (OpMode.CSP, OpMode.CSV, OpMode.CST)


@dataclass(frozen=True)
class Var:
    """One EDS variable (a VAR object or a sub-entry)."""

    name: str
    dtype: int
    access: str  # ro, rw, wo, const
    default: str | int
    pdo: bool = False
    low: int | None = None
    high: int | None = None


@dataclass(frozen=True)
class Obj:
    """One EDS object: a VAR (``subs`` empty) or an ARRAY/RECORD of ``subs`` (sub 0 first)."""

    index: int
    name: str
    var: Var | None = None
    subs: dict[int, Var] = field(default_factory=dict)
    record: bool = True


def _var(index: int, name: str, dtype: int, access: str, default: str | int, **kw) -> Obj:
    return Obj(index, name, var=Var(name, dtype, access, default, **kw))


def _n(count: int) -> Var:
    return Var("Highest sub-index supported", U8, "ro", count)


def _pdo_comm(index: int, cob: str, trans: int, valid: bool, tpdo: bool) -> Obj:
    kind = "TPDO" if tpdo else "RPDO"
    cob_value = cob if valid else f"$NODEID+{PDO_NOT_VALID + int(cob.split('+')[1], 0):#x}"
    subs = {
        0: _n(6 if tpdo else 5),
        1: Var("COB-ID used by PDO", U32, "rw", cob_value),
        2: Var("Transmission type", U8, "rw", trans),
        3: Var("Inhibit time", U16, "rw", 0),
        5: Var("Event timer", U16, "rw", 0),
    }
    if tpdo:
        subs[6] = Var("SYNC start value", U8, "rw", 0)
    return Obj(index, f"{kind} communication parameter {(index & 0xF) + 1}", subs=subs)


def _pdo_map(index: int, entries: tuple[int, ...], tpdo: bool) -> Obj:
    kind = "TPDO" if tpdo else "RPDO"
    subs = {0: Var("Number of mapped objects", U8, "rw", len(entries), low=0, high=8)}
    for k in range(1, 9):
        value = entries[k - 1] if k <= len(entries) else 0
        subs[k] = Var(f"Mapped object {k}", U32, "rw", f"{value:#010x}")
    return Obj(index, f"{kind} mapping parameter {(index & 0xF) + 1}", subs=subs)


def _m(index: int, sub: int, bits: int) -> int:
    return index << 16 | sub << 8 | bits


# Default mappings (API.md §4)
RPDO_DEFAULTS = (
    (_m(0x6040, 0, 16), _m(0x607A, 0, 32), _m(0x60B2, 0, 16)),
    (_m(0x6040, 0, 16), _m(0x6071, 0, 16)),
    (_m(0x60FF, 0, 32), _m(0x60B1, 0, 32)),
    (_m(0x6060, 0, 8), _m(0x6072, 0, 16)),
)
TPDO_DEFAULTS = (
    (_m(0x6041, 0, 16), _m(0x6064, 0, 32), _m(0x6077, 0, 16)),
    (_m(0x606C, 0, 32), _m(0x60F4, 0, 32)),
    (_m(0x6061, 0, 8), _m(0x603F, 0, 16), _m(0x6074, 0, 16)),
    (_m(0x1001, 0, 8),),
)
RPDO_VALID = (True, False, True, True)  # CW only in one valid RPDO by default
TPDO_VALID = (True, False, False, False)
TPDO_TYPES = (1, 1, 1, 255)


def _objects() -> list[Obj]:
    objs: list[Obj] = [
        _var(0x1000, "Device type", U32, "ro", "0x00020192"),
        _var(0x1001, "Error register", U8, "ro", 0, pdo=True),
        Obj(
            0x1003,
            "Pre-defined error field",
            subs={0: Var("Number of errors", U8, "rw", 0, low=0, high=0)}
            | {k: Var(f"Standard error field {k}", U32, "ro", 0) for k in range(1, 9)},
            record=False,
        ),
        _var(0x1005, "COB-ID SYNC message", U32, "rw", "0x00000080"),
        _var(0x1006, "Communication cycle period", U32, "rw", 0),
        _var(0x1007, "Synchronous window length", U32, "rw", 0),
        _var(0x1008, "Manufacturer device name", VSTR, "const", "vrc emulated CiA 402 servo"),
        _var(0x100A, "Manufacturer software version", VSTR, "const", "0.1.0"),
        _var(0x1014, "COB-ID EMCY", U32, "rw", "$NODEID+0x80"),
        Obj(
            0x1016,
            "Consumer heartbeat time",
            subs={0: _n(2)}
            | {k: Var(f"Consumer heartbeat time {k}", U32, "rw", 0) for k in (1, 2)},
            record=False,
        ),
        _var(0x1017, "Producer heartbeat time", U16, "rw", 0),
        Obj(
            0x1018,
            "Identity object",
            subs={
                0: _n(4),
                1: Var("Vendor-ID", U32, "ro", 0),
                2: Var("Product code", U32, "ro", 0x402),
                3: Var("Revision number", U32, "ro", 1),
                4: Var("Serial number", U32, "ro", 0),
            },
        ),
        _var(0x1019, "Synchronous counter overflow value", U8, "rw", 0, low=0, high=240),
        Obj(
            0x1200,
            "SDO server parameter",
            subs={
                0: _n(2),
                1: Var("COB-ID client to server", U32, "ro", "$NODEID+0x600"),
                2: Var("COB-ID server to client", U32, "ro", "$NODEID+0x580"),
            },
        ),
    ]
    for k in range(4):
        objs.append(
            _pdo_comm(0x1400 + k, f"$NODEID+{0x200 + 0x100 * k:#x}", 1, RPDO_VALID[k], False)
        )
    for k in range(4):
        objs.append(_pdo_map(0x1600 + k, RPDO_DEFAULTS[k], False))
    for k in range(4):
        objs.append(
            _pdo_comm(
                0x1800 + k, f"$NODEID+{0x180 + 0x100 * k:#x}", TPDO_TYPES[k], TPDO_VALID[k], True
            )
        )
    for k in range(4):
        objs.append(_pdo_map(0x1A00 + k, TPDO_DEFAULTS[k], True))
    objs += [
        _var(0x603F, "Error code", U16, "ro", 0, pdo=True),
        _var(0x6040, "Controlword", U16, "rw", 0, pdo=True),
        _var(0x6041, "Statusword", U16, "ro", 0, pdo=True),
        _var(0x605A, "Quick stop option code", I16, "rw", 2, low=0, high=8),
        _var(0x605B, "Shutdown option code", I16, "rw", 0, low=0, high=1),
        _var(0x605C, "Disable operation option code", I16, "rw", 1, low=0, high=1),
        _var(0x605D, "Halt option code", I16, "rw", 1, low=1, high=4),
        _var(0x605E, "Fault reaction option code", I16, "rw", 2, low=0, high=4),
        _var(0x6060, "Modes of operation", I8, "rw", 0, pdo=True),
        _var(0x6061, "Modes of operation display", I8, "ro", 0, pdo=True),
        _var(0x6062, "Position demand value", I32, "ro", 0, pdo=True),
        _var(0x6063, "Position actual internal value", I32, "ro", 0, pdo=True),
        _var(0x6064, "Position actual value", I32, "ro", 0, pdo=True),
        _var(0x6065, "Following error window", U32, "rw", 10000),
        _var(0x6066, "Following error time out", U16, "rw", 10),
        _var(0x6067, "Position window", U32, "rw", 100),
        _var(0x6068, "Position window time", U16, "rw", 0),
        _var(0x606C, "Velocity actual value", I32, "ro", 0, pdo=True),
        _var(0x6071, "Target torque", I16, "rw", 0, pdo=True),
        _var(0x6072, "Max torque", U16, "rw", 3000, pdo=True),
        _var(0x6073, "Max current", U16, "rw", 3000),
        _var(0x6074, "Torque demand", I16, "ro", 0, pdo=True),
        _var(0x6075, "Motor rated current", U32, "rw", 1000),
        _var(0x6076, "Motor rated torque", U32, "rw", 1000, low=1),
        _var(0x6077, "Torque actual value", I16, "ro", 0, pdo=True),
        _var(0x607A, "Target position", I32, "rw", 0, pdo=True),
        Obj(
            0x607D,
            "Software position limit",
            subs={
                0: _n(2),
                1: Var("Min position limit", I32, "rw", 0),
                2: Var("Max position limit", I32, "rw", 0),
            },
            record=False,
        ),
        _var(0x6080, "Max motor speed", U32, "rw", 3000),
        _var(0x6085, "Quick stop deceleration", U32, "rw", 10_000_000),
        Obj(
            0x608F,
            "Position encoder resolution",
            subs={
                0: _n(2),
                1: Var("Encoder increments", U32, "rw", 4096, low=1),
                2: Var("Motor revolutions", U32, "rw", 1, low=1),
            },
            record=False,
        ),
        Obj(
            0x6091,
            "Gear ratio",
            subs={
                0: _n(2),
                1: Var("Motor shaft revolutions", U32, "rw", 1, low=1),
                2: Var("Driving shaft revolutions", U32, "rw", 1, low=1),
            },
            record=False,
        ),
        _var(0x6098, "Homing method", I8, "rw", 0),
        Obj(
            0x6099,
            "Homing speeds",
            subs={
                0: _n(2),
                1: Var("Speed during search for switch", U32, "rw", 0),
                2: Var("Speed during search for zero", U32, "rw", 0),
            },
            record=False,
        ),
        _var(0x609A, "Homing acceleration", U32, "rw", 0),
        _var(0x60B0, "Position offset", I32, "rw", 0, pdo=True),
        _var(0x60B1, "Velocity offset", I32, "rw", 0, pdo=True),
        _var(0x60B2, "Torque offset", I16, "rw", 0, pdo=True),
        Obj(
            0x60C2,
            "Interpolation time period",
            subs={
                0: _n(2),
                1: Var("Interpolation time period value", U8, "rw", 4, low=1),
                2: Var("Interpolation time index", I8, "rw", -3, low=-6, high=-1),
            },
        ),
        _var(0x60E0, "Positive torque limit value", U16, "rw", 3000, pdo=True),
        _var(0x60E1, "Negative torque limit value", U16, "rw", 3000, pdo=True),
        _var(0x60F4, "Following error actual value", I32, "ro", 0, pdo=True),
        _var(0x60FF, "Target velocity", I32, "rw", 0, pdo=True),
        _var(
            0x6502,
            "Supported drive modes",
            U32,
            "ro",
            f"{supported_modes_bits(SUPPORTED_MODES):#010x}",
        ),
    ]
    return objs


OBJECTS: tuple[Obj, ...] = tuple(_objects())


def _raw(v: Var, value: object = None) -> str:
    """The EDS text of a default: a ``$NODEID+…`` or hex string as given, numbers in decimal."""
    value = v.default if value is None else value
    if isinstance(value, str):
        return value
    return str(int(value))


def build_od(values: Mapping[tuple[int, int], object] | None = None,
             node_id: int | None = None) -> canopen.ObjectDictionary:
    """The drive's object dictionary as a ``canopen.ObjectDictionary`` built from
    :data:`OBJECTS`.

    ``values`` (optional) maps (index, sub) to a node's own values (its power-on values: node
    ID resolved in the COB-IDs, gear, encoder, limits, rated torque); they replace the generic
    defaults, so the file describes that node as it answers over SDO. ``node_id`` is recorded
    as the dictionary's node ID.
    """
    od = canopen.ObjectDictionary()
    od.node_id = node_id
    info = od.device_information
    info.vendor_name, info.vendor_number = "vrc", 0
    info.product_name, info.product_number = "vrc servo drive", 0x402
    info.revision_number = 1
    info.allowed_baudrates = {125e3, 250e3, 500e3, 800e3, 1000e3}
    info.simple_boot_up_master, info.simple_boot_up_slave = False, True
    info.granularity = 8
    info.dynamic_channels_supported = info.group_messaging = info.LSS_supported = False
    info.nr_of_RXPDO = info.nr_of_TXPDO = 4
    for i in range(2, 8):  # dummy entries 0x0002-0x0007 are accepted in RPDO mappings
        dummy = canopen.objectdictionary.ODVariable(f"Dummy{i:04d}", i, 0)
        dummy.data_type, dummy.access_type = i, "const"
        od.add_object(dummy)
    values = values or {}

    def variable(v: Var, index: int, sub: int) -> canopen.objectdictionary.ODVariable:
        var = canopen.objectdictionary.ODVariable(v.name, index, sub)
        var.data_type, var.access_type, var.pdo_mappable = v.dtype, v.access, v.pdo
        var.default_raw = _raw(v, values.get((index, sub)))
        var.min, var.max = v.low, v.high
        return var

    for o in OBJECTS:
        if o.var is not None:
            od.add_object(variable(o.var, o.index, 0))
            continue
        kind = canopen.objectdictionary.ODRecord if o.record else canopen.objectdictionary.ODArray
        obj = kind(o.name, o.index)
        for sub, v in o.subs.items():
            obj.add_member(variable(v, o.index, sub))
        od.add_object(obj)
    return od


def write_eds(path: str | Path, values: Mapping[tuple[int, int], object] | None = None,
              node_id: int | None = None) -> Path:
    """Write the EDS (CiA 306) of :func:`build_od` with ``canopen.export_od``; returns the
    path. This is the project's only EDS writer (the shipped file is made by it, too)."""
    path = Path(path)
    od = build_od(values, node_id)
    # export_od keeps the FileInfo of a dictionary it imported itself; give ours the same way
    setattr(od, "__edsFileInfo", {
        "FileName": path.name, "FileVersion": 1, "FileRevision": 0, "EDSVersion": "4.0",
        "Description": "vrc emulated CiA 402 servo drive (CSP/CSV/CST)"
                       + (f", node {node_id}" if node_id else ""),
        "CreatedBy": "vrc",
    })  # fmt: skip
    with path.open("w", encoding="ascii") as f:
        canopen.export_od(od, f, doc_type="eds")
    return path


@functools.lru_cache(maxsize=1)
def _parsed() -> canopen.ObjectDictionary:
    # Made once per process (imported_od: not parsed); node ids differ only in the
    # $NODEID-relative defaults.
    return imported_od()


_BASE_ID = 1


def imported_od() -> canopen.ObjectDictionary:
    """The shipped EDS as ``canopen.import_od(EDS_PATH, 1)`` gives it, built from
    :data:`OBJECTS`, which the file is written from (:func:`write_eds`), instead of parsed:
    about 1 ms instead of 25 ms of every run's start. The same objects, in the file's order,
    with every attribute the import sets (defaults converted for node 1, ``relative`` for
    $NODEID defaults); only the file's [FileInfo] (its creation date) is not carried. A test
    holds it equal to canopen's parse."""
    od = build_od()
    od.node_id = None  # (the file has no [DeviceComissioning] section)
    info = od.device_information
    info.allowed_baudrates = {int(rate) for rate in info.allowed_baudrates}
    info.granularity = bool(info.granularity)
    objects = sorted(od.indices.values(), key=_file_order)
    od.indices, od.names = {}, {}
    for obj in objects:
        od.add_object(obj)
        members = getattr(obj, "subindices", None)
        if members is None:
            _as_imported(obj)
            continue
        subs = [members[k] for k in sorted(members)]
        obj.subindices, obj.names = {}, {}
        for var in subs:
            _as_imported(var)
            obj.add_member(var)
    return od


def _file_order(obj) -> tuple[int, int]:
    """The order of the sections ``canopen.export_od`` writes, which its import adds: dummy
    entries, mandatory objects (0x1000, 0x1001, 0x1018), optional ones, manufacturer ones
    (0x2000-0x5FFF), each by index."""
    i = obj.index
    if i < 0x1000:
        return 0, i
    if i in (0x1000, 0x1001, 0x1018):
        return 1, i
    return (3 if 0x2000 <= i < 0x6000 else 2), i


def _as_imported(var: canopen.objectdictionary.ODVariable) -> None:
    """The attributes canopen's EDS import derives from a variable's text: the converted
    default (node :data:`_BASE_ID`) and ``relative`` (the limits are the table's integers, as
    the import reads them back)."""
    raw = getattr(var, "default_raw", None)  # (set only where the file has a default)
    if raw is not None:
        var.relative = "$NODEID" in raw
        var.default = _converted(var.data_type, raw)


def _converted(data_type: int, raw: str) -> object:
    """A default's value as the EDS import converts its text (``$NODEID`` = node 1)."""
    if data_type == VSTR:
        return raw
    text = raw.replace(" ", "").upper()
    if "$NODEID" in text:
        return int(re.sub(r"\+?\$NODEID\+?", "", text), 0) + _BASE_ID
    return int(text, 0)


@functools.lru_cache(maxsize=128)
def load_od(node_id: int) -> canopen.ObjectDictionary:
    """The shipped EDS as ``canopen.import_od`` gives it for ``node_id`` (cached; do not mutate):
    the one dictionary (:func:`imported_od`) with its $NODEID-relative defaults (COB-IDs)
    re-based on ``node_id``; every other object is shared between the node ids."""
    base = _parsed()
    if node_id == _BASE_ID:
        return base
    od = _clone(base)
    od.indices, od.names = dict(base.indices), dict(base.names)
    shift = node_id - _BASE_ID
    for index, obj in base.indices.items():
        subs = getattr(obj, "subindices", None)
        if subs is None:  # a plain variable
            if obj.relative:
                var = _rebased(obj, shift, od)
                od.indices[index] = od.names[obj.name] = var
            continue
        if not any(v.relative for v in subs.values()):
            continue
        rec = _clone(obj)
        rec.subindices, rec.names = dict(subs), dict(obj.names)
        rec.parent = od
        for sub, v in subs.items():
            new = _rebased(v, shift, rec) if v.relative else _clone(v)
            new.parent = rec
            rec.subindices[sub] = rec.names[v.name] = new
        od.indices[index] = od.names[obj.name] = rec
    return od


def _clone(obj):
    """A shallow copy of one of canopen's dictionary objects: what ``copy.copy`` gives for these
    plain instances (a new object with the same attribute dict), without its reduce protocol
    (a third of a fresh process's dictionary cost)."""
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    return new


def _rebased(var, shift: int, parent):
    new = _clone(var)
    new.default = var.default + shift
    new.parent = parent
    return new


def main() -> int:
    """Write the generic EDS file next to this module (``python -m vrc.drives.eds``)."""
    write_eds(EDS_PATH)
    print(f"wrote {EDS_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
