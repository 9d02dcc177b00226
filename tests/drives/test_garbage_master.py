"""A master that sends garbage: each frame below and the drives' CiA 301 answer to it.

Two drives (nodes 1 and 2) on a lock-step bus, booted into PRE-OPERATIONAL (rows marked OP
run after an NMT start). Expected answers are written out as frames from CiA 301 (SDO abort
frame 0x80 | index | sub | abort code, EMCY = code | error register | 5 zero bytes), with the
codes of CANopenNode's tables (0x8210 RPDO shorter than mapped: dropped; 0x8220 longer: used).
After the whole table the drives still work: an SDO read and a SYNC → TPDO exchange succeed.
"""

from __future__ import annotations

import struct

import pytest

from tests.drives.helpers import DecoupledArm, axis


def abort(node: int, index: int, sub: int, code: int) -> str:
    """The SDO abort frame of node ``node`` as ``ID#HEX``."""
    return f"{0x580 + node:03X}#" + struct.pack("<BHBI", 0x80, index, sub, code).hex().upper()


def emcy(node: int, code: int, register: int) -> str:
    return f"{0x80 + node:03X}#" + struct.pack("<HB5x", code, register).hex().upper()


# (what, NMT state needed, COB-ID, data hex, expected answer frames)
TABLE = [
    ("SDO upload of an unknown index 0x2000", "PRE", 0x601, "4000200000000000",
     [abort(1, 0x2000, 0, 0x06020000)]),
    ("SDO upload of an unknown sub-index 0x1018:9", "PRE", 0x601, "4018100900000000",
     [abort(1, 0x1018, 9, 0x06090011)]),
    ("SDO download to the read-only statusword 0x6041", "PRE", 0x601, "2B41600000000000",
     [abort(1, 0x6041, 0, 0x06010002)]),
    ("SDO download of 4 bytes into the 16-bit controlword", "PRE", 0x601, "2340600006000000",
     [abort(1, 0x6040, 0, 0x06070012)]),
    ("SDO download of an unsupported mode 0x6060 = 5", "PRE", 0x601, "2F60600005000000",
     [abort(1, 0x6060, 0, 0x06090030)]),
    ("SDO block download request", "PRE", 0x601, "C240600000000000",
     [abort(1, 0x6040, 0, 0x05040001)]),
    ("SDO upload segment without an initiate", "PRE", 0x602, "6000000000000000",
     [abort(2, 0, 0, 0x05040001)]),
    ("SDO download segment without an initiate", "PRE", 0x602, "0000000000000000",
     [abort(2, 0, 0, 0x05040001)]),
    ("PDO mapping written while the PDO is valid", "PRE", 0x601, "2F001A0000000000",
     [abort(1, 0x1A00, 0, 0x06010000)]),
    ("TPDO2 mapping entry while sub 0 is not 0", "PRE", 0x601, "23011A0120000021",
     [abort(1, 0x1A01, 1, 0x06010000)]),
    ("TPDO2 mapping cleared (sub 0 = 0)", "PRE", 0x601, "2F011A0000000000",
     ["581#60011A0000000000"]),
    ("TPDO2 mapping entry: object 0x2100 does not exist", "PRE", 0x601, "23011A0120000021",
     [abort(1, 0x1A01, 1, 0x06020000)]),
    ("TPDO2 mapping entry: 0x6065 is not mappable", "PRE", 0x601, "23011A0120006560",
     [abort(1, 0x1A01, 1, 0x06040041)]),
    ("TPDO2 mapping entry: 0x6064 with 16 instead of 32 bits", "PRE", 0x601, "23011A0110006460",
     [abort(1, 0x1A01, 1, 0x06040043)]),
    ("SDO request of 3 bytes (malformed: SDO frames have 8)", "PRE", 0x601, "400010", []),
    ("SDO request with no data", "PRE", 0x601, "", []),
    ("SDO request to a node that does not exist (node 9)", "PRE", 0x609, "4000100000000000", []),
    ("NMT start addressed to an unknown node 9", "PRE", 0x000, "0109", []),
    ("NMT frame of one byte", "PRE", 0x000, "01", []),
    ("NMT with an unknown command 0x55", "PRE", 0x000, "5500", []),
    ("RPDO in PRE-OPERATIONAL (not processed)", "PRE", 0x201, "0600000000000000", []),
    ("RPDO1 of 2 bytes for an 8-byte mapping", "OP", 0x201, "0600",
     [emcy(1, 0x8210, 0x11)]),
    ("the same short RPDO again (error already signalled)", "OP", 0x201, "0600", []),
    ("RPDO1 of 8 bytes (right length: error cleared)", "OP", 0x201, "0000000000000000", []),
    ("RPDO1 of 2 bytes again (signalled again)", "OP", 0x201, "0600", [emcy(1, 0x8210, 0x11)]),
    ("RPDO4 of 8 bytes for a 3-byte mapping", "OP", 0x502, "0800000000000000",
     [emcy(2, 0x8220, 0x11)]),
    ("SYNC-class COB-ID 0x081 (EMCY of node 1) from the master", "OP", 0x081,
     "0000000000000000", []),
    ("heartbeat of a node that does not exist", "OP", 0x77E, "05", []),
]


def frames(msgs) -> list[str]:
    return [f"{m.arbitration_id:03X}#{bytes(m.data).hex().upper()}" for m in msgs]


@pytest.fixture
def drives(rig):
    system, master = rig([axis(), axis()], DecoupledArm([1.0, 1.0]))
    system.power_on()
    return system, master


def test_garbage_frames_get_the_cia301_answers(drives):
    system, master = drives
    started = False
    for what, state, cob, data, expected in TABLE:
        if state == "OP" and not started:
            assert master.nmt(0x01) == []
            started = True
        got = frames(master.send(cob, bytes.fromhex(data)))
        assert got == expected, what
    # nodes still fine: right states, SDO and SYNC -> TPDO work
    assert [n.nmt_state.name for n in system.nodes] == ["OPERATIONAL", "OPERATIONAL"]
    assert all(n.state.name == "SWITCH_ON_DISABLED" for n in system.nodes)
    assert master.read(2, 0x1000) & 0xFFFF == 0x0192
    assert [m.arbitration_id for m in master.sync()] == [0x181, 0x182]
    system.advance(0.004)  # the plant and supervision run on


def test_an_overlong_rpdo_is_used_a_short_one_dropped(drives):
    system, master = drives
    master.nmt(0x01)
    node = system.node(1)
    master.send(0x201, bytes.fromhex("0600"))  # short: dropped, CW not applied at SYNC
    master.sync()
    assert node.state.name == "SWITCH_ON_DISABLED"
    # 9 bytes is not a classical frame; an FD master could send it: the first 8 are mapped
    master.send(0x201, bytes.fromhex("060000000000000000"))
    master.sync()
    assert node.state.name == "READY_TO_SWITCH_ON"


def test_a_cycle_period_that_is_no_multiple_of_the_inner_step(rig):
    # 0x1006 = 4100 µs with a 0.25 ms inner step: a SYNC-driven drive advances whole steps
    system, master = rig([axis()], DecoupledArm([1.0]), auto_advance=True)
    system.power_on()
    master.write(1, 0x1006, 0, 4100, "I")
    master.nmt(0x01)
    for _ in range(3):
        assert [m.arbitration_id for m in master.sync()] == [0x181]
    assert system.time == pytest.approx(3 * 0.004)  # round(4.1 ms / 0.25 ms) = 16 steps
