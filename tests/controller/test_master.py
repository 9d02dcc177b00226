"""The CANopen master against the emulated drives on the lock-step bus.

Oracles from outside the master: an independent ``canopen`` SDO client reads back what the master
configured; expected bus values are computed by hand from the robot file (counts, ‰) and packed
with explicit ``int.to_bytes``; the bus load is recomputed with ``drives.timing`` from the frame
sizes; the CiA 402 transition table of ``vrc.drives.cia402`` checks the enabling sequence.
"""

from __future__ import annotations

import math
import struct
import warnings

import canopen
import numpy as np
import pytest
from vrc.controller.master import (
    BootError,
    CanopenMaster,
    ConfigurationError,
    FaultKind,
    HeartbeatConsumer,
    MasterConfig,
    MasterState,
)
from vrc.controller.master.master import _enable_step, _interpolation_period
from vrc.controller.master.supervision import Fault, decode_emcy
from vrc.controller.model import load_robot
from vrc.controller.servo import ControlLaw, JointReference, ServoCommand, SetpointKind
from vrc.controller.sim import ServoSim, axis_params
from vrc.drives import DriveSystem, LockstepBus
from vrc.drives.cia402 import TRANSITIONS, Command, Controlword, State402, decode_command
from vrc.drives.eds import EDS_PATH
from vrc.drives.timing import BusTiming, FrameSpec, check_cycle, frame_time, servo_cycle


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


def _started(puma, law):
    sim = ServoSim(puma, law)
    sim.start((puma.q_min + puma.q_max) / 2)
    return sim


def _independent_client(sim):
    """A second SDO client (plain canopen, not vrc's master) on the same lock-step channel."""
    bus = LockstepBus(channel=sim.master.bus.hub.name)
    net = canopen.Network(bus)
    bus.set_receive_callback(lambda m: net.notify(m.arbitration_id, m.data, m.timestamp))
    nodes = {n: net.add_node(n, str(EDS_PATH)) for n in sim.master.config.node_ids}
    return bus, nodes


@pytest.mark.parametrize(
    ("law", "mode", "rpdo1", "tpdo1"),
    [
        (ControlLaw.DECENTRALIZED, 8, [0x60400010, 0x607A0020, 0x60B20010],
         [0x60410010, 0x60640020, 0x60770010]),
        (ControlLaw.COMPUTED_TORQUE, 10, None, [0x60410010, 0x60640020, 0x606C0020]),
    ],
)
def test_configuration_read_back_by_an_independent_sdo_client(puma, law, mode, rpdo1, tpdo1):
    sim = _started(puma, law)
    bus, nodes = _independent_client(sim)
    cycle_ms = round(sim.profile.cycle_s * 1000)
    for slot, (node_id, node) in enumerate(nodes.items()):
        sdo = node.sdo
        assert sdo[0x6060].raw == mode and sdo[0x6061].raw == mode
        assert (sdo[0x60C2][1].raw, sdo[0x60C2][2].raw) == (cycle_ms, -3)
        assert sdo[0x1006].raw == cycle_ms * 1000
        assert sdo[0x1017].raw == sim.master.config.heartbeat_ms
        counts_per_rad = puma.gear_ratio[slot] * puma.encoder_counts[slot] / (2 * math.pi)
        assert sdo[0x607D][1].raw == round(puma.q_min[slot] * counts_per_rad)
        assert sdo[0x607D][2].raw == round(puma.q_max[slot] * counts_per_rad)
        assert sdo[0x6072].raw == int(puma.tau_peak[slot] / puma.tau_rated[slot] * 1000)
        mapped = [sdo[0x1A00][i].raw for i in range(1, sdo[0x1A00][0].raw + 1)]
        assert mapped == tpdo1
        assert sdo[0x1800][1].raw == 0x180 + node_id and sdo[0x1800][2].raw == 1
        for k in (1, 2, 3):  # every other TPDO disabled (COB-ID bit 31)
            assert sdo[0x1801 + k - 1][1].raw & 0x80000000
        entries = [sdo[0x1600][i].raw for i in range(1, sdo[0x1600][0].raw + 1)]
        if rpdo1 is not None:
            assert entries == rpdo1 and sdo[0x1400][1].raw == 0x200 + node_id
        else:
            # One shared 24-byte RPDO 0x200: this node's CW + target torque at its own slot,
            # 32-bit dummies (UNSIGNED32 = 0x0007) for the five others.
            dummy = 0x00070020
            assert entries == [dummy] * slot + [0x60400010, 0x60710010] + [dummy] * (5 - slot)
            assert sdo[0x1400][1].raw == 0x200
    bus.shutdown()
    sim.close()


def test_golden_rpdo_frames_for_known_set_points(puma):
    tau = np.array([10.0, -20.0, 5.0, 1.0, -1.0, 0.5])
    sim = _started(puma, ControlLaw.COMPUTED_TORQUE)
    frames = sim.master.encode(ServoCommand(SetpointKind.TORQUE, np.zeros(6), np.zeros(6), tau))
    assert len(frames) == 1 and frames[0].arbitration_id == 0x200 and frames[0].is_fd
    expected = b""
    for i in range(6):
        permille = round(tau[i] / puma.tau_rated[i] * 1000)  # ‰ of rated (motor × gear) torque
        expected += (0x000F).to_bytes(2, "little") + permille.to_bytes(2, "little", signed=True)
    assert bytes(frames[0].data) == expected
    sim.close()

    sim = _started(puma, ControlLaw.FEEDFORWARD)
    q = np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6])
    qd = np.array([1.0, -1.0, 0.5, 2.0, -2.0, 0.1])
    frames = sim.master.encode(ServoCommand(SetpointKind.POSITION, q, qd, tau))
    # In COB-ID (arbitration) order: every RPDO1, then every RPDO2.
    assert [f.arbitration_id for f in frames] == [
        c + n for c in (0x200, 0x300) for n in range(1, 7)]
    for i in range(6):
        cpr = puma.gear_ratio[i] * puma.encoder_counts[i] / (2 * math.pi)
        def le(value, size):
            return round(value).to_bytes(size, "little", signed=True)

        rpdo1 = le(0x000F, 2) + le(q[i] * cpr, 4) + le(tau[i] / puma.tau_rated[i] * 1000, 2)
        assert bytes(frames[i].data) == rpdo1
        assert bytes(frames[6 + i].data) == le(qd[i] * cpr, 4)
        assert not frames[i].is_fd
    sim.close()


def test_tpdo_feedback_is_the_plant_state_to_one_encoder_count(puma):
    sim = _started(puma, ControlLaw.COMPUTED_TORQUE)
    hold = ServoCommand(SetpointKind.TORQUE, np.zeros(6), np.zeros(6), puma.gravity(sim.system.q))
    counts_per_rad = puma.gear_ratio * puma.encoder_counts / (2 * math.pi)
    h = 1.0 / sim.inner_rate_hz
    for _ in range(20):
        sim.master.sync()
        fb = sim.master.feedback()
        truth = sim.system.snapshot()
        # Half a count of rounding, plus the motion of one inner step: the drive's encoder
        # value is the one its last inner-loop step read.
        bound = (0.5 + np.abs(truth.qd) * h * counts_per_rad) / counts_per_rad
        assert np.all(np.abs(fb.q - truth.q) <= bound + 1e-12)
        np.testing.assert_allclose(fb.qd, truth.qd, atol=0.05)
        assert fb.complete and fb.states == (State402.OPERATION_ENABLED,) * 6
        sim.master.command(hold)
        sim.system.advance(sim.profile.cycle_s)
    sim.close()


@pytest.mark.parametrize(
    ("law", "rpdo", "tpdo", "shared"),
    [
        (ControlLaw.DECENTRALIZED, [8], [8], 0),
        (ControlLaw.FEEDFORWARD, [8, 4], [8], 0),
        (ControlLaw.COMPUTED_TORQUE, [], [10], 24),
    ],
)
def test_measured_bus_load_matches_the_timing_model_and_fits(puma, law, rpdo, tpdo, shared):
    sim = ServoSim(puma, law)
    ref_q = (puma.q_min + puma.q_max) / 2
    sim.start(ref_q)
    hold = JointReference(ref_q, np.zeros(6), np.zeros(6))
    seen = []
    for _ in range(30):
        sim.cycle(hold, hold)
        seen.append(sim.master.bus.hub.cycle_stats)
    fd = sim.profile.fd
    timing = (BusTiming(1_000_000, 5_000_000) if fd else BusTiming(1_000_000))
    frames = servo_cycle(6, rpdo, tpdo, fd=fd, shared_rpdo_bytes=shared)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no BusLoadWarning: below 70 %
        load = check_cycle(frames, timing, sim.profile.cycle_s)
    # Each cycle carries exactly the servo frames of the timing model plus the heartbeats
    # (1-byte classical frames) that fell into it: staggered, at most two per cycle.
    heartbeat = frame_time(FrameSpec(1), timing)
    extra = [st.frames - len(frames) for st in seen]
    assert set(extra) <= {0, 1, 2} and max(extra) >= 1
    for st, n_hb in zip(seen, extra, strict=True):
        assert st.busy_s - n_hb * heartbeat == pytest.approx(load.busy_s, rel=1e-9)
    assert load.load < 0.7
    sim.close()


def test_enabling_sequence_follows_the_cia402_transition_table():
    # From each start state, the master's controlwords must reach OPERATION ENABLED through
    # the profile's own transition table (the drive's view of the same words).
    for start in (State402.SWITCH_ON_DISABLED, State402.READY_TO_SWITCH_ON,
                  State402.SWITCHED_ON, State402.FAULT, State402.QUICK_STOP_ACTIVE):
        state, cw, prev = start, 0, 0
        for _ in range(6):
            if state is State402.OPERATION_ENABLED:
                break
            cw = _enable_step(state, cw)
            command = decode_command(cw, prev)
            prev = cw
            if command is not Command.NONE:
                state = TRANSITIONS.get((state, command), (state, 0))[0]
        assert state is State402.OPERATION_ENABLED, start
        assert _enable_step(state, cw) == Controlword.ENABLE_OPERATION


def test_a_missing_node_is_a_boot_error_naming_it(puma):
    channel = "test-master-boot"
    drive_bus, master_bus = LockstepBus(channel=channel), LockstepBus(channel=channel)
    params = axis_params(puma)
    system = DriveSystem(drive_bus, params, dynamics=puma, q0=np.zeros(6))
    config = MasterConfig(node_ids=(1, 2, 3, 4, 5, 9), torque_mode=False)
    master = CanopenMaster(master_bus, params, config, clock=lambda: drive_bus.hub.time)
    system.power_on()
    with pytest.raises(BootError, match=r"node\(s\) 9"):
        master.boot()
    master.close()
    drive_bus.shutdown()
    master_bus.shutdown()


def test_refused_sdo_writes_name_node_object_and_abort_code(puma):
    sim = _started(puma, ControlLaw.DECENTRALIZED)
    with pytest.raises(ConfigurationError, match=r"node 2: .*0x6041:0.*read only \(0x06010002\)"):
        sim.master._write(2, 0x6041, 0, 5)
    with pytest.raises(ConfigurationError, match=r"value range \(0x06090030\)"):
        sim.master._write(2, 0x6060, 0, 99)
    sim.close()


def test_interpolation_period_encoding_and_a_cycle_it_cannot_express():
    assert _interpolation_period(0.004) == (4, -3)
    assert _interpolation_period(0.001) == (1, -3)
    assert _interpolation_period(0.0005) == (5, -4)
    with pytest.raises(ConfigurationError, match="0x60C2"):
        _interpolation_period(1.0 / 3000.0)


def test_heartbeat_consumer_and_emcy_decoding():
    hb = HeartbeatConsumer((1, 2), consumer_time=0.05)
    assert hb.expired(10.0) == []  # not monitored before the first heartbeat
    hb.beat(1, 0x05, 0.00)
    hb.beat(2, 0x05, 0.03)
    hb.beat(7, 0x05, 0.03)  # not ours: ignored
    assert hb.expired(0.05) == [] and hb.expired(0.0501) == [1] and hb.expired(0.0801) == [1, 2]
    # The frame layout of canopen's own EMCY consumer (code U16, register U8, 5 bytes).
    data = struct.pack("<HB5s", 0x8611, 0x21, b"\x01\x02\x03\x04\x05")
    assert data == canopen.emcy.EMCY_STRUCT.pack(0x8611, 0x21, b"\x01\x02\x03\x04\x05")
    assert decode_emcy(data) == (0x8611, 0x21, b"\x01\x02\x03\x04\x05")
    assert decode_emcy(b"\x10\x43") == (0x4310, 0, b"\0" * 5)  # short frames are padded
    f = Fault(FaultKind.EMCY, 3, 1.2041, 0x8611, 0x21, "following error")
    assert f.describe() == "drive 3: emergency message 0x8611 (following error) at 1.204 s"


def test_master_rejects_mismatched_parameters(puma):
    bus = LockstepBus(channel="test-master-mismatch")
    with pytest.raises(ConfigurationError, match="6 axis parameter sets for 2 nodes"):
        CanopenMaster(bus, axis_params(puma), MasterConfig((1, 2), False), clock=lambda: 0.0)
    bus.shutdown()


def test_master_state_after_start(puma):
    sim = _started(puma, ControlLaw.PD_GRAVITY)
    assert sim.master.state is MasterState.RUNNING and sim.master.running
    assert sim.master.faults == []
    sim.close()


def test_torque_mode_on_classical_can_maps_velocity_into_a_second_tpdo(puma):
    from vrc.controller.servo import CycloidTrajectory
    from vrc.controller.sim import BusProfile

    sim = ServoSim(puma, ControlLaw.PD_GRAVITY, profile=BusProfile(0.004, fd=False))
    q0 = (puma.q_min + puma.q_max) / 2
    sim.start(q0)
    bus, nodes = _independent_client(sim)
    sdo = nodes[3].sdo
    assert [sdo[0x1A00][i].raw for i in (1, 2)] == [0x60410010, 0x60640020]
    assert sdo[0x1A01][0].raw == 1 and sdo[0x1A01][1].raw == 0x606C0020
    assert not sdo[0x1801][1].raw & 0x80000000  # TPDO2 valid
    assert [sdo[0x1600][i].raw for i in (1, 2)] == [0x60400010, 0x60710010]
    bus.shutdown()
    run = sim.run(CycloidTrajectory(q0, np.full(6, 0.1), np.full(6, 0.5), dwell=0.0))
    sim.close()
    assert run.faults == () and run.stats.max_all < 0.05
    # Velocity comes from 0x606C, not from position differences: smooth at rest.
    assert np.max(np.abs(run.qd[-10:])) < 1e-2


def test_a_shared_fd_rpdo_has_room_for_seven_axes_only():
    from vrc.controller.master import build_images

    assert len(build_images(tuple(range(1, 8)), True, False, True)) == 7
    with pytest.raises(ConfigurationError, match="at most 7 axes"):
        build_images(tuple(range(1, 9)), True, False, True)
