"""CiA 402 power state machine of the emulated drive, every transition, checked against canopen's
own statusword decoding (State402.SW_MASK) as the independent oracle."""

import pytest
from canopen.profiles.p402 import State402 as CanopenState
from vrc.drives.cia402 import EmcyCode, State402, decode_state

from tests.drives.helpers import DecoupledArm, axis

NAME = {
    State402.SWITCH_ON_DISABLED: "SWITCH ON DISABLED",
    State402.READY_TO_SWITCH_ON: "READY TO SWITCH ON",
    State402.SWITCHED_ON: "SWITCHED ON",
    State402.OPERATION_ENABLED: "OPERATION ENABLED",
    State402.QUICK_STOP_ACTIVE: "QUICK STOP ACTIVE",
    State402.FAULT_REACTION_ACTIVE: "FAULT REACTION ACTIVE",
    State402.FAULT: "FAULT",
}


def canopen_state(sw: int) -> str:
    for name, (mask, value) in CanopenState.SW_MASK.items():
        if sw & mask == value:
            return name
    return "?"


@pytest.fixture
def drive(rig):
    system, master = rig([axis()], DecoupledArm([0.5], viscous=0.5))
    system.power_on()
    master.nmt(0x01)
    master.write(1, 0x6060, 0, 8, "b")
    return system, master


def sw(master):
    return master.read(1, 0x6041, 0, "<H")


def cw(master, value):
    master.write(1, 0x6040, 0, value, "H")


PATHS = [
    # (controlwords, expected states after each) — transitions 2..10
    ([0x06, 0x07, 0x0F, 0x07, 0x06, 0x00], ["READY TO SWITCH ON", "SWITCHED ON",
     "OPERATION ENABLED", "SWITCHED ON", "READY TO SWITCH ON", "SWITCH ON DISABLED"]),
    ([0x06, 0x0F, 0x06], ["READY TO SWITCH ON", "OPERATION ENABLED", "READY TO SWITCH ON"]),
    ([0x06, 0x0F, 0x00], ["READY TO SWITCH ON", "OPERATION ENABLED", "SWITCH ON DISABLED"]),
    ([0x06, 0x07, 0x00], ["READY TO SWITCH ON", "SWITCHED ON", "SWITCH ON DISABLED"]),
    ([0x06, 0x07, 0x02], ["READY TO SWITCH ON", "SWITCHED ON", "SWITCH ON DISABLED"]),
    ([0x06, 0x02], ["READY TO SWITCH ON", "SWITCH ON DISABLED"]),
    ([0x06, 0x0F, 0x02, 0x00], ["READY TO SWITCH ON", "OPERATION ENABLED",
     "QUICK STOP ACTIVE", "SWITCH ON DISABLED"]),
]


@pytest.mark.parametrize(("words", "states"), PATHS)
def test_transitions(drive, words, states):
    system, master = drive
    assert canopen_state(sw(master)) == "SWITCH ON DISABLED"  # transitions 0 + 1 at power-on
    for word, expected in zip(words, states, strict=True):
        cw(master, word)
        status = sw(master)
        assert canopen_state(status) == expected
        assert NAME[decode_state(status)] == expected
        assert NAME[system.node(1).state] == expected


def test_quick_stop_ramps_then_switch_on_disabled(drive):
    system, master = drive
    master.write(1, 0x6060, 0, 9, "b")  # CSV
    for word in (0x06, 0x07, 0x0F):
        cw(master, word)
    master.write(1, 0x60FF, 0, 200_000, "i")  # increments/s
    for _ in range(100):
        system.advance(0.004)
    assert system.qd[0] > 0.25
    cw(master, 0x02)
    assert system.node(1).state is State402.QUICK_STOP_ACTIVE
    t0, w0 = system.time, system.qd[0] * 100.0
    while system.node(1).state is State402.QUICK_STOP_ACTIVE:
        system.advance(0.001)
        assert system.time - t0 < 0.5
    # ramp at the quick-stop deceleration (max motor speed / 50 ms by default)
    assert system.time - t0 == pytest.approx(w0 / axis().decel, abs=0.01)
    assert system.node(1).state is State402.SWITCH_ON_DISABLED
    q_stop = system.q[0]
    system.advance(0.1)
    assert system.qd[0] == 0.0 and system.q[0] == q_stop  # brake closed


def test_quick_stop_option_6_stays_and_transition_16(drive):
    system, master = drive
    master.write(1, 0x605A, 0, 6, "h")
    for word in (0x06, 0x07, 0x0F, 0x02):
        cw(master, word)
    for _ in range(50):
        system.advance(0.004)
    assert canopen_state(sw(master)) == "QUICK STOP ACTIVE"
    cw(master, 0x0F)
    assert canopen_state(sw(master)) == "OPERATION ENABLED"


def test_transition_16_refused_with_option_2(drive):
    system, master = drive
    for word in (0x06, 0x07, 0x0F, 0x02, 0x0F):
        cw(master, word)
    assert system.node(1).state is State402.QUICK_STOP_ACTIVE


def test_fault_reaction_fault_and_reset(drive):
    system, master = drive
    for word in (0x06, 0x07, 0x0F):
        cw(master, word)
    master.rx.clear()
    system.inject_fault(1, EmcyCode.MOTOR_TEMPERATURE)
    emcy = [m for m in master.rx if m.arbitration_id == 0x81]
    assert [bytes(m.data) for m in emcy] == [bytes.fromhex("1043090000000000")]  # 0x4310, reg 0x09
    assert canopen_state(sw(master)) == "FAULT REACTION ACTIVE"
    system.advance(0.1)
    assert canopen_state(sw(master)) == "FAULT"
    assert master.read(1, 0x603F, 0, "<H") == 0x4310
    assert master.read(1, 0x1003, 1) == 0x4310 and master.read(1, 0x1003, 0, "<B") == 1
    cw(master, 0x00)
    assert canopen_state(sw(master)) == "FAULT"  # only a fault reset leaves FAULT
    replies = master.send(0x601, bytes.fromhex("2B40600080000000"))  # CW 0x0080 fault reset
    assert canopen_state(sw(master)) == "SWITCH ON DISABLED"  # transition 15
    assert [bytes(m.data) for m in replies if m.arbitration_id == 0x81] == [bytes(8)]
    assert master.read(1, 0x603F, 0, "<H") == 0
    assert master.read(1, 0x1001, 0, "<B") == 0


def test_persistent_fault_refuses_reset(drive):
    system, master = drive
    system.inject_fault(1, EmcyCode.DC_LINK_OVER_VOLTAGE, persistent=True)
    system.advance(0.004)
    cw(master, 0x00)
    cw(master, 0x80)
    assert system.node(1).state is State402.FAULT
    system.clear_persistent_fault(1)
    cw(master, 0x00)
    cw(master, 0x80)
    assert system.node(1).state is State402.SWITCH_ON_DISABLED
