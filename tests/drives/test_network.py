"""NMT, heartbeat producer/consumer, fault injection, PDO features (shared RPDO with dummy
entries, CAN FD mapping, event-driven TPDO, length errors) and measured bus load."""

import struct

import pytest
from vrc.drives import BusTiming, cycle_load, servo_cycle
from vrc.drives.cia402 import EmcyCode, NmtState, State402

from tests.drives.helpers import DecoupledArm, axis


@pytest.fixture
def pair(rig):
    system, master = rig([axis(), axis()], DecoupledArm([1.0, 1.0]))
    system.power_on()
    return system, master


def ids(msgs):
    return [m.arbitration_id for m in msgs]


def test_nmt_states_gate_services(pair):
    system, master = pair
    master.nmt(0x02, 1)  # stop node 1
    assert system.node(1).nmt_state is NmtState.STOPPED
    assert master.send(0x601, bytes.fromhex("4041600000000000")) == []  # no SDO when stopped
    master.nmt(0x01)  # start all
    assert ids(master.sync()) == [0x181, 0x182]
    master.nmt(0x80, 2)
    assert ids(master.sync()) == [0x181]


def test_reset_node_restores_defaults_and_boots(pair):
    system, master = pair
    master.write(1, 0x6065, 0, 777, "I")
    master.write(1, 0x1017, 0, 50, "H")
    replies = master.nmt(0x81, 1)
    assert [(m.arbitration_id, bytes(m.data)) for m in replies] == [(0x701, b"\x00")]
    assert master.read(1, 0x6065) == round(0.5 * axis().counts_per_rad)
    assert master.read(1, 0x1017, 0, "<H") == 0
    assert system.node(1).nmt_state is NmtState.PRE_OPERATIONAL
    replies = master.nmt(0x82, 2)
    assert ids(replies) == [0x702]


def test_heartbeat_producer_in_virtual_time(pair):
    system, master = pair
    master.write(2, 0x1017, 0, 10, "H")
    beats = []
    system.bus.hub.add_listener(lambda m: beats.append(m) if m.arbitration_id == 0x702 else None)
    for _ in range(25):
        system.advance(0.004)  # 100 ms
    assert len(beats) == 10
    assert all(bytes(b.data) == b"\x7f" for b in beats)  # pre-operational
    system.stop_heartbeat(2)
    beats.clear()
    system.advance(0.1)
    assert beats == []


def test_heartbeat_consumer_timeout_faults_the_drive(pair):
    system, master = pair
    master.nmt(0x01)
    master.enable(1, 8)
    master.write(1, 0x1016, 1, (0x7F << 16) | 50, "I")  # watch node 127 (the master), 50 ms
    for _ in range(10):
        master.send(0x77F, b"\x05")
        system.advance(0.02)
    assert system.node(1).state is State402.OPERATION_ENABLED
    master.rx.clear()
    for _ in range(4):
        system.advance(0.02)
    assert system.node(1).state in (State402.FAULT_REACTION_ACTIVE, State402.FAULT)
    assert system.node(1).values[(0x603F, 0)] == EmcyCode.HEARTBEAT
    emcy = [bytes(m.data) for m in master.rx if m.arbitration_id == 0x81]
    assert emcy == [bytes.fromhex("3081110000000000")]  # 0x8130, generic + communication


def test_lost_tpdo_and_dead_node(pair):
    system, master = pair
    master.nmt(0x01)
    system.drop_tpdo(2, pdo=1)
    assert ids(master.sync()) == [0x181]
    assert ids(master.sync()) == [0x181, 0x182]
    system.kill_node(1)
    assert ids(master.sync()) == [0x182]
    assert master.send(0x601, bytes.fromhex("4041600000000000")) == []


def test_injected_fault_reports_node_and_code(pair):
    system, master = pair
    master.nmt(0x01)
    master.rx.clear()
    system.inject_fault(2, EmcyCode.CONTINUOUS_OVER_CURRENT)
    assert [(m.arbitration_id, bytes(m.data)) for m in master.rx] == [
        (0x82, bytes.fromhex("1023030000000000"))  # 0x2310, generic + current
    ]
    assert system.node(2).fault_reason == "injected CONTINUOUS_OVER_CURRENT"
    assert system.node(1).state is State402.SWITCH_ON_DISABLED


def test_shared_rpdo_with_dummy_entries(pair):
    system, master = pair
    # one 8-byte RPDO on COB-ID 0x210 carries both axes' target positions
    for node, entries in ((1, (0x607A0020, 0x00040020)), (2, (0x00040020, 0x607A0020))):
        master.write(node, 0x1401, 1, 0x80000210, "I")
        master.write(node, 0x1601, 0, 0, "B")
        for k, e in enumerate(entries, 1):
            master.write(node, 0x1601, k, e, "I")
        master.write(node, 0x1601, 0, 2, "B")
        master.write(node, 0x1401, 1, 0x210, "I")
    master.nmt(0x01)
    master.send(0x210, struct.pack("<ii", 1111, -2222))
    master.sync()
    assert system.loops.p_target == [1111, -2222]


def test_fd_node_maps_12_bytes_and_sends_fd_frames(rig):
    system, master = rig([axis()], DecoupledArm([1.0]), can_fd=True)
    system.power_on()
    master.write(1, 0x1800, 1, 0x80000181, "I")
    master.write(1, 0x1A00, 0, 0, "B")
    for k, e in enumerate((0x60410010, 0x60640020, 0x606C0020, 0x60770010), 1):
        master.write(1, 0x1A00, k, e, "I")
    master.write(1, 0x1A00, 0, 4, "B")  # 96 bits: allowed with FD
    master.write(1, 0x1800, 1, 0x181, "I")
    master.nmt(0x01)
    (tpdo,) = master.sync()
    assert tpdo.is_fd and tpdo.bitrate_switch and len(tpdo.data) == 12
    assert system.cycle_frames()[0].n_bytes == 12


def test_event_driven_tpdo_with_event_timer(pair):
    system, master = pair
    master.write(1, 0x1803, 1, 0x80000481, "I")
    master.write(1, 0x1803, 5, 20, "H")  # event timer 20 ms
    master.write(1, 0x1803, 1, 0x481, "I")  # type 255, maps the error register
    master.nmt(0x01)
    sent = []
    hub = system.bus.hub
    hub.add_listener(lambda m: sent.append(m.timestamp) if m.arbitration_id == 0x481 else None)
    for _ in range(25):
        system.advance(0.004)
    assert len(sent) == 5  # first at once, then every 20 ms of 100 ms
    system.inject_fault(1, EmcyCode.GENERIC)
    system.advance(0.004)
    assert len(sent) == 6  # the error register changed: sent at once


def test_short_rpdo_raises_pdo_length_emcy(pair):
    _, master = pair
    master.nmt(0x01)
    replies = master.send(0x201, b"\x0f\x00")
    assert [(m.arbitration_id, bytes(m.data[:2])) for m in replies] == [(0x81, b"\x10\x82")]


def test_measured_cycle_load_matches_the_timing_model(pair):
    system, master = pair
    timing = BusTiming(1_000_000)
    system.bus.hub.configure_timing(timing)
    master.nmt(0x01)
    for _ in range(3):
        master.sync()
        for n in (1, 2):
            master.send(0x200 + n, struct.pack("<Hih", 0, 0, 0))
        system.advance(0.004)
    master.sync()
    frames = system.cycle_frames() + servo_cycle(2, [8], [])
    expected = cycle_load(frames, timing, 0.004)
    assert system.bus.hub.cycle_stats.busy_s == pytest.approx(expected.busy_s)
    assert system.bus.hub.cycle_stats.load == pytest.approx(expected.load)


def test_tpdo_type_0_sends_on_sync_only_when_changed(pair):
    _, master = pair
    master.write(1, 0x1800, 2, 0, "B")  # synchronous acyclic
    master.nmt(0x01)
    assert ids(master.sync()) == [0x181, 0x182]
    assert ids(master.sync()) == [0x182]  # node 1 unchanged: nothing
    master.write(1, 0x6040, 0, 0x06, "H")  # statusword changes
    assert ids(master.sync()) == [0x181, 0x182]


def test_event_rpdo_applies_on_reception(pair):
    system, master = pair
    master.write(1, 0x1400, 2, 255, "B")
    master.nmt(0x01)
    master.send(0x201, struct.pack("<Hih", 0x06, 0, 0))
    assert system.node(1).state is State402.READY_TO_SWITCH_ON  # no SYNC needed
    master.write(2, 0x1400, 2, 1, "B")
    master.send(0x202, struct.pack("<Hih", 0x06, 0, 0))
    assert system.node(2).state is State402.SWITCH_ON_DISABLED  # synchronous: waits
    master.sync()
    assert system.node(2).state is State402.READY_TO_SWITCH_ON
