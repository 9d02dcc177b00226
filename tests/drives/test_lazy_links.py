"""The drives compile written PDOs and derive their dispatch lazily: a frame right after an SDO
re-mapping (no time passing, no other call in between) already meets the new mapping, as it
did when every write rebuilt them. Driven by the raw-frame master of the test helpers (CiA 301
requests packed by hand, not vrc's master)."""

from __future__ import annotations

from tests.drives.helpers import DecoupledArm, axis

START = 0x01


def _remap_rpdo2(m, node: int, trans_type: int) -> None:
    """CiA 301 re-mapping of RPDO2 to target torque 0x6071 alone (INTEGER16) on 0x300 + node."""
    m.write(node, 0x1401, 1, 0x80000300 + node, "I")  # invalid while re-mapped
    m.write(node, 0x1601, 0, 0, "B")
    m.write(node, 0x1601, 1, 0x60710010, "I")
    m.write(node, 0x1601, 0, 1, "B")
    m.write(node, 0x1401, 2, trans_type, "B")
    m.write(node, 0x1401, 1, 0x300 + node, "I")  # valid


def test_a_remapped_synchronous_rpdo_takes_the_next_frame(rig):
    system, m = rig([axis(), axis()], DecoupledArm([1.0, 1.0]))
    system.power_on()
    m.nmt(START)
    _remap_rpdo2(m, 2, 1)
    m.send(0x302, (-321).to_bytes(2, "little", signed=True))
    assert system.node(2).values[(0x6071, 0)] == 0  # synchronous: latched at the SYNC
    m.sync()
    assert system.node(2).values[(0x6071, 0)] == -321
    assert system.node(1).values[(0x6071, 0)] == 0


def test_a_remapped_event_rpdo_acts_at_once(rig):
    system, m = rig([axis()], DecoupledArm([1.0]))
    system.power_on()
    m.nmt(START)
    _remap_rpdo2(m, 1, 255)
    m.send(0x301, (77).to_bytes(2, "little", signed=True))
    assert system.node(1).values[(0x6071, 0)] == 77


def test_a_remapped_tpdo_answers_the_next_sync(rig):
    system, m = rig([axis()], DecoupledArm([1.0]))
    system.power_on()
    m.nmt(START)
    m.write(1, 0x1802, 1, 0x80000381, "I")
    m.write(1, 0x1A02, 0, 0, "B")
    m.write(1, 0x1A02, 1, 0x60410010, "I")  # statusword alone
    m.write(1, 0x1A02, 0, 1, "B")
    m.write(1, 0x1802, 2, 1, "B")
    m.write(1, 0x1802, 1, 0x381, "I")
    frames = {f.arbitration_id: bytes(f.data) for f in m.sync()}
    assert frames[0x381] == (0x0240).to_bytes(2, "little")  # switch on disabled + remote


def test_a_new_sync_cob_id_takes_effect_at_once(rig):
    system, m = rig([axis()], DecoupledArm([1.0]))
    system.power_on()
    m.nmt(START)
    assert any(f.arbitration_id == 0x181 for f in m.sync())
    m.write(1, 0x1005, 0, 0x81, "I")
    assert not any(f.arbitration_id == 0x181 for f in m.send(0x80))  # not the SYNC any more
    assert any(f.arbitration_id == 0x181 for f in m.send(0x81))
