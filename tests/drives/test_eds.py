"""The shipped EDS: generated from the object table by canopen.export_od, loadable by canopen,
complete."""

import canopen
from vrc.drives.cia402 import OpMode, supported_modes_bits
from vrc.drives.eds import EDS_PATH, write_eds

# CANOPEN.md §1.1 plus the communication objects the brief names
REQUIRED = [
    0x1000, 0x1001, 0x1003, 0x1005, 0x1006, 0x1007, 0x1014, 0x1016, 0x1017, 0x1018, 0x1019,
    *range(0x1400, 0x1404), *range(0x1600, 0x1604), *range(0x1800, 0x1804), *range(0x1A00, 0x1A04),
    0x603F, 0x6040, 0x6041, 0x605A, 0x605B, 0x605C, 0x605D, 0x605E, 0x6060, 0x6061, 0x6062,
    0x6063, 0x6064, 0x6065, 0x6066, 0x6067, 0x6068, 0x606C, 0x6071, 0x6072, 0x6073, 0x6074,
    0x6075, 0x6076, 0x6077, 0x607A, 0x607D, 0x6080, 0x608F, 0x6091, 0x6098, 0x6099, 0x609A,
    0x60B0, 0x60B1, 0x60B2, 0x60C2, 0x60E0, 0x60E1, 0x60F4, 0x60FF, 0x6502,
]


def _entries(od: canopen.ObjectDictionary) -> dict:
    out = {}
    for obj in od.values():
        for var in obj.subindices.values() if hasattr(obj, "subindices") else [obj]:
            out[(var.index, var.subindex)] = (
                var.name, var.data_type, var.access_type, var.default, var.pdo_mappable,
                var.min, var.max)  # fmt: skip
    return out


def test_shipped_file_matches_generator(tmp_path):
    # compared as canopen parses them (export_od stamps the modification date)
    fresh = write_eds(tmp_path / "fresh.eds")
    shipped = _entries(canopen.import_od(str(EDS_PATH), 7))
    assert shipped == _entries(canopen.import_od(str(fresh), 7))
    assert len(shipped) > 150


def test_loads_with_canopen_and_has_every_object():
    od = canopen.import_od(str(EDS_PATH), 5)
    missing = [hex(i) for i in REQUIRED if i not in od]
    assert not missing
    assert od[0x1000].default & 0xFFFF == 0x0192  # CiA 402 device
    assert od[0x6502].default == supported_modes_bits((OpMode.CSP, OpMode.CSV, OpMode.CST))
    assert od[0x6502].default == 0x380
    # node-relative COB-IDs resolved by canopen for node 5
    assert od[0x1800][1].default == 0x185
    assert od[0x1400][1].default == 0x205
    assert od[0x1014].default == 0x85
    assert od[0x1801][1].default == 0x80000285  # TPDO2 disabled by default


def test_pdo_mappable_flags_follow_the_table():
    od = canopen.import_od(str(EDS_PATH), 1)
    for index in (0x6040, 0x6041, 0x6060, 0x6061, 0x6064, 0x606C, 0x6071, 0x6077, 0x607A,
                  0x60B1, 0x60B2, 0x60F4, 0x60FF):
        assert od[index].pdo_mappable, hex(index)
    for index in (0x6065, 0x6066, 0x6076, 0x605A):
        assert not od[index].pdo_mappable, hex(index)


def test_default_mappings_fit_classical_frames():
    od = canopen.import_od(str(EDS_PATH), 1)
    for base in (0x1600, 0x1A00):
        for k in range(4):
            n = od[base + k][0].default
            bits = sum(od[base + k][s].default & 0xFF for s in range(1, n + 1))
            assert bits <= 64
