"""Byte-exact frames of the emulated drive: SDO expedited upload/download, SYNC → TPDO, aborts,
segmented transfers. Expected bytes follow CiA 301 and the capture in CANOPEN.md §2.3."""

import struct

import pytest
from vrc.drives.cia402 import SdoAbortCode

from tests.drives.helpers import DecoupledArm, axis


@pytest.fixture
def one(rig):
    system, master = rig([axis()], DecoupledArm([1.0]))
    system.power_on()
    return system, master


def frames(msgs):
    return [f"{m.arbitration_id:03X}#{bytes(m.data).hex().upper()}" for m in msgs]


def test_bootup_frame(rig):
    system, master = rig([axis()], DecoupledArm([1.0]), node_ids=[3])
    master.rx.clear()
    system.power_on()
    assert frames(master.rx) == ["703#00"]


def test_sdo_expedited_upload_statusword(one):
    _, master = one
    reply = master.send(0x601, bytes.fromhex("4041600000000000"))
    assert frames(reply) == ["581#4B41600040020000"]  # SW 0x0240: switch on disabled + remote


def test_sdo_expedited_download_controlword(one):
    system, master = one
    reply = master.send(0x601, bytes.fromhex("2B40600006000000"))
    assert frames(reply) == ["581#6040600000000000"]
    assert system.node(1).state.name == "READY_TO_SWITCH_ON"


def test_sync_pdo_exchange(one):
    _, master = one
    assert master.sync() == []  # PRE-OPERATIONAL: no PDOs
    master.nmt(0x01)
    assert frames(master.sync()) == ["181#4002000000000000"]
    # RPDO1 (CW + target position + torque offset) takes effect at the next SYNC
    master.send(0x201, bytes.fromhex("0600000000000000"))
    assert frames(master.sync()) == ["181#3102000000000000"]  # SW 0x0231 ready to switch on


@pytest.mark.parametrize(
    ("request_hex", "code"),
    [
        ("4000200000000000", SdoAbortCode.NO_OBJECT),  # upload of 0x2000
        ("2B41600000000000", SdoAbortCode.READ_ONLY),  # download to the statusword
        ("2B5A600009000000", SdoAbortCode.VALUE_RANGE),  # quick-stop option 9 (0..8)
        ("2F60600005000000", SdoAbortCode.VALUE_RANGE),  # mode 5 is not in 0x6502
        ("4040600900000000", SdoAbortCode.NO_SUBINDEX),
        ("2340600001000000", SdoAbortCode.LENGTH_TOO_HIGH),  # 4 bytes into a U16
        ("C040600000000000", SdoAbortCode.BAD_COMMAND),  # block download refused
    ],
)
def test_abort_frames(one, request_hex, code):
    _, master = one
    req = bytes.fromhex(request_hex)
    reply = master.sdo_raw(1, req)
    assert reply == struct.pack("<BHBI", 0x80, *struct.unpack_from("<HB", req, 1), int(code))


def test_segmented_upload_of_device_name(one):
    _, master = one
    reply = master.sdo_raw(1, bytes.fromhex("4008100000000000"))
    assert reply[0] == 0x41
    size = struct.unpack_from("<I", reply, 4)[0]
    data, toggle = b"", 0
    while True:
        seg = master.sdo_raw(1, bytes([0x60 | toggle << 4]) + bytes(7))
        assert (seg[0] >> 4) & 1 == toggle
        n = 7 - ((seg[0] >> 1) & 7)
        data += seg[1 : 1 + n]
        toggle ^= 1
        if seg[0] & 1:
            break
    assert len(data) == size
    assert data == b"vrc emulated CiA 402 servo"


def test_segmented_download_and_toggle_error(one):
    system, master = one
    assert master.sdo_raw(1, bytes.fromhex("2117100004000000"))[0] == 0x60  # 0x1017, 4 bytes?
    # 0x1017 is U16: the segmented payload of 4 bytes must be refused as too long
    reply = master.sdo_raw(1, bytes([0x07]) + struct.pack("<I", 100) + bytes(3))
    assert reply[0] == 0x80
    assert struct.unpack_from("<I", reply, 4)[0] == SdoAbortCode.LENGTH_TOO_HIGH
    assert master.sdo_raw(1, bytes.fromhex("2117100002000000"))[0] == 0x60
    reply = master.sdo_raw(1, bytes([0x10 | 0x0B]) + struct.pack("<H", 100) + bytes(5))
    assert struct.unpack_from("<I", reply, 4)[0] == SdoAbortCode.TOGGLE_BIT
    assert master.sdo_raw(1, bytes.fromhex("2117100002000000"))[0] == 0x60
    assert master.sdo_raw(1, bytes([0x0B]) + struct.pack("<H", 100) + bytes(5))[0] == 0x20
    assert system.node(1).values[(0x1017, 0)] == 100


def test_bad_requests_never_raise(one):
    _, master = one
    for data in (b"", b"\x60", bytes(8), bytes([0xFF] * 8), bytes([0xA0] + [0] * 7)):
        master.send(0x601, data)  # answered with an abort or ignored, never an exception
