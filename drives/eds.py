"""The drive's electronic data sheet (CiA 306 EDS): object table, writer and cached loader.

The shipped file ``drives/cia402_servo.eds`` is generated from :data:`OBJECTS` by
``python -m drives.eds`` (a test checks the two agree). Axis-specific values (rated torque,
encoder resolution, limits) are not in the EDS; each node sets them at power-on like a DCF.
"""

from __future__ import annotations

import copy
import functools
import sys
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


def _fmt(value: str | int) -> str:
    return value if isinstance(value, str) else str(value)


def _var_lines(v: Var) -> list[str]:
    lines = [
        f"ParameterName={v.name}",
        "ObjectType=0x7",
        f"DataType={v.dtype:#06x}",
        f"AccessType={v.access}",
        f"DefaultValue={_fmt(v.default)}",
        f"PDOMapping={int(v.pdo)}",
    ]
    if v.low is not None:
        lines.append(f"LowLimit={v.low}")
    if v.high is not None:
        lines.append(f"HighLimit={v.high}")
    return lines


def render_eds() -> str:
    """The EDS text (CiA 306) of the emulated servo drive."""
    mandatory = [o.index for o in OBJECTS if o.index in (0x1000, 0x1001, 0x1018)]
    optional = [o.index for o in OBJECTS if o.index < 0x2000 and o.index not in mandatory]
    optional += [o.index for o in OBJECTS if o.index >= 0x6000]
    out = [
        "[FileInfo]",
        "FileName=cia402_servo.eds",
        "FileVersion=1",
        "FileRevision=0",
        "EDSVersion=4.0",
        "Description=vrc emulated CiA 402 servo drive (CSP/CSV/CST); generated by drives/eds.py",
        "CreatedBy=vrc",
        "",
        "[DeviceInfo]",
        "VendorName=vrc",
        "VendorNumber=0",
        "ProductName=vrc servo drive",
        "ProductNumber=0x402",
        "RevisionNumber=1",
        "BaudRate_10=0",
        "BaudRate_20=0",
        "BaudRate_50=0",
        "BaudRate_125=1",
        "BaudRate_250=1",
        "BaudRate_500=1",
        "BaudRate_800=1",
        "BaudRate_1000=1",
        "SimpleBootUpMaster=0",
        "SimpleBootUpSlave=1",
        "Granularity=8",
        "DynamicChannelsSupported=0",
        "GroupMessaging=0",
        "NrOfRXPDO=4",
        "NrOfTXPDO=4",
        "LSS_Supported=0",
        "",
        "[DummyUsage]",
    ]
    out += [f"Dummy{i:04d}={0 if i == 1 else 1}" for i in range(1, 8)]
    out += ["", "[Comments]", "Lines=0", "", "[MandatoryObjects]"]
    out += [f"SupportedObjects={len(mandatory)}"]
    out += [f"{k}={i:#06x}" for k, i in enumerate(mandatory, 1)]
    out += ["", "[OptionalObjects]", f"SupportedObjects={len(optional)}"]
    out += [f"{k}={i:#06x}" for k, i in enumerate(optional, 1)]
    out += ["", "[ManufacturerObjects]", "SupportedObjects=0", ""]
    for o in OBJECTS:
        out.append(f"[{o.index:04X}]")
        if o.var is not None:
            out += _var_lines(o.var)
        else:
            out += [
                f"ParameterName={o.name}",
                f"ObjectType={'0x9' if o.record else '0x8'}",
                f"SubNumber={len(o.subs)}",
            ]
            for sub, v in o.subs.items():
                out += ["", f"[{o.index:04X}sub{sub:X}]", *_var_lines(v)]
        out.append("")
    return "\n".join(out)


@functools.lru_cache(maxsize=1)
def _parsed() -> canopen.ObjectDictionary:
    # The EDS is parsed once per process (~20 ms each, 12 times per run before: 6 drives and
    # the master's 6 remote nodes); node ids differ only in the $NODEID-relative defaults.
    return canopen.import_od(str(EDS_PATH), _BASE_ID)


_BASE_ID = 1


@functools.lru_cache(maxsize=128)
def load_od(node_id: int) -> canopen.ObjectDictionary:
    """The shipped EDS as ``canopen.import_od`` gives it for ``node_id`` (cached; do not mutate):
    the one parsed dictionary with its $NODEID-relative defaults (COB-IDs) re-based on
    ``node_id``; every other object is shared between the node ids."""
    base = _parsed()
    if node_id == _BASE_ID:
        return base
    od = copy.copy(base)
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
        rec = copy.copy(obj)
        rec.subindices, rec.names = dict(subs), dict(obj.names)
        rec.parent = od
        for sub, v in subs.items():
            new = _rebased(v, shift, rec) if v.relative else copy.copy(v)
            new.parent = rec
            rec.subindices[sub] = rec.names[v.name] = new
        od.indices[index] = od.names[obj.name] = rec
    return od


def _rebased(var, shift: int, parent):
    new = copy.copy(var)
    new.default = var.default + shift
    new.parent = parent
    return new


def main() -> int:
    """Write the EDS file next to this module (``python -m drives.eds``)."""
    EDS_PATH.write_text(render_eds(), encoding="ascii")
    print(f"wrote {EDS_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
