"""canopen's RemoteNode (the independent stack, not vrc code) against the emulated drives over the
lock-step bus, single-threaded: SDO reads/writes of every mapped object, abort codes, segmented
transfers, reading and re-mapping the PDO configuration, PDO decoding by canopen."""

import canopen
import pytest
from canopen.sdo.exceptions import SdoAbortedError
from vrc.drives import LockstepBus
from vrc.drives.cia402 import SdoAbortCode
from vrc.drives.eds import EDS_PATH

from tests.drives.helpers import DecoupledArm, axis


@pytest.fixture
def remote(rig):
    system, _ = rig([axis(), axis()], DecoupledArm([1.0, 1.0]), node_ids=[4, 9])
    bus = LockstepBus(hub=system.bus.hub)
    net = canopen.Network(bus)
    bus.set_receive_callback(lambda m: net.notify(m.arbitration_id, m.data, m.timestamp))
    nodes = {n: net.add_node(canopen.RemoteNode(n, str(EDS_PATH))) for n in (4, 9)}
    system.power_on()
    yield system, net, nodes
    bus.shutdown()


def _mapped(od):
    for obj in od.values():
        subs = obj.subindices.values() if hasattr(obj, "subindices") else [obj]
        for var in subs:
            if var.pdo_mappable and var.index >= 0x1000:
                yield var


def _test_value(var):
    """A writable value for var that the drive must accept (within range, harmless)."""
    special = {0x6040: 0x0000, 0x6060: 8, 0x6072: 1000, 0x60E0: 1000, 0x60E1: 1000}
    if var.index in special:
        return special[var.index]
    return 7 if var.data_type in (0x2, 0x3, 0x4) else 5


def test_bootup_seen_by_canopen_nmt(remote):
    _, _, nodes = remote
    assert all(node.nmt.state == "PRE-OPERATIONAL" for node in nodes.values())


def test_sdo_read_and_write_of_every_mapped_object(remote):
    system, _, nodes = remote
    node = nodes[9]
    mapped = list(_mapped(node.object_dictionary))
    # every object of the default mappings is among them
    from vrc.drives.eds import RPDO_DEFAULTS, TPDO_DEFAULTS

    indices = {v.index for v in mapped}
    assert {e >> 16 for m in RPDO_DEFAULTS + TPDO_DEFAULTS for e in m} <= indices
    for var in mapped:
        value = var.decode_raw(node.sdo.upload(var.index, var.subindex))
        assert value == system.node(9).values[(var.index, var.subindex)]
        if var.access_type == "rw":
            new = _test_value(var)
            node.sdo.download(var.index, var.subindex, var.encode_raw(new))
            assert var.decode_raw(node.sdo.upload(var.index, var.subindex)) == new
            assert system.node(9).values[(var.index, var.subindex)] == new
    assert len(mapped) == 22


def test_sdo_abort_codes(remote):
    _, _, nodes = remote
    sdo = nodes[4].sdo
    with pytest.raises(SdoAbortedError) as e:
        sdo.upload(0x2345, 0)
    assert e.value.code == SdoAbortCode.NO_OBJECT == 0x06020000
    with pytest.raises(SdoAbortedError) as e:
        sdo["Statusword"].raw = 6
    assert e.value.code == SdoAbortCode.READ_ONLY == 0x06010002
    with pytest.raises(SdoAbortedError) as e:
        sdo.download(0x605E, 0, (9).to_bytes(2, "little"))  # fault reaction option 0..4
    assert e.value.code == SdoAbortCode.VALUE_RANGE == 0x06090030
    with pytest.raises(SdoAbortedError) as e:
        sdo.download(0x6060, 0, (1).to_bytes(1, "little"))  # profile position: not in 0x6502
    assert e.value.code == 0x06090030


def test_segmented_transfers(remote):
    _, _, nodes = remote
    sdo = nodes[4].sdo
    assert sdo["Manufacturer device name"].raw == "vrc emulated CiA 402 servo"
    sdo.download(0x6065, 0, (12345).to_bytes(4, "little"), force_segment=True)
    assert sdo["Following error window"].raw == 12345


def test_pdo_configuration_read_and_remap(remote):
    system, net, nodes = remote
    node = nodes[4]
    node.tpdo.read()
    node.rpdo.read()
    assert [v.index for v in node.tpdo[1].map] == [0x6041, 0x6064, 0x6077]
    assert node.tpdo[1].enabled and node.tpdo[1].trans_type == 1 and node.tpdo[1].cob_id == 0x184
    assert not node.tpdo[2].enabled
    assert [v.index for v in node.rpdo[1].map] == [0x6040, 0x607A, 0x60B2]
    # remap TPDO2 (velocity + following error) every 2nd SYNC, CiA 301 procedure via canopen
    node.tpdo[2].clear()
    node.tpdo[2].add_variable(0x606C)
    node.tpdo[2].add_variable(0x6041)
    node.tpdo[2].trans_type = 2
    node.tpdo[2].enabled = True
    node.tpdo[2].save()
    drive = system.node(4)
    assert drive.tpdos[1].valid and drive.tpdos[1].keys == ((0x606C, 0), (0x6041, 0))
    net.nmt.state = "OPERATIONAL"
    seen = []
    net.subscribe(0x284, lambda cob, data, ts: seen.append(bytes(data)))
    for _ in range(4):
        net.send_message(0x80, b"")
        system.advance(0.004)
    assert len(seen) == 2  # every 2nd SYNC
    assert node.tpdo[2]["Statusword"].raw == 0x0240


def test_pdo_mapping_validation_aborts(remote):
    _, _, nodes = remote
    sdo = nodes[4].sdo
    with pytest.raises(SdoAbortedError) as e:  # mapping change while the PDO is valid
        sdo.download(0x1A00, 0, b"\x00")
    assert e.value.code == SdoAbortCode.UNSUPPORTED_ACCESS
    sdo.download(0x1801, 1, (0x80000284).to_bytes(4, "little"))  # TPDO2 already invalid
    sdo.download(0x1A01, 0, b"\x00")
    with pytest.raises(SdoAbortedError) as e:  # the controlword is not TPDO-readable-only
        sdo.download(0x1A01, 1, (0x60650020).to_bytes(4, "little"))  # 0x6065 not mappable
    assert e.value.code == SdoAbortCode.NOT_MAPPABLE
    for k, entry in enumerate((0x60640020, 0x606C0020, 0x60F40020), 1):
        sdo.download(0x1A01, k, entry.to_bytes(4, "little"))
    with pytest.raises(SdoAbortedError) as e:  # 96 bits > 64
        sdo.download(0x1A01, 0, b"\x03")
    assert e.value.code == SdoAbortCode.PDO_LENGTH_EXCEEDED
    with pytest.raises(SdoAbortedError) as e:  # COB-ID change of a valid PDO
        sdo.download(0x1800, 1, (0x190).to_bytes(4, "little"))
    assert e.value.code == SdoAbortCode.VALUE_RANGE
    with pytest.raises(SdoAbortedError) as e:  # restricted COB-ID (an SDO channel)
        sdo.download(0x1801, 1, (0x604).to_bytes(4, "little"))
    assert e.value.code == SdoAbortCode.VALUE_RANGE
