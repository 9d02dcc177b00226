"""Faults on the lock-step bus end the motion in a controlled stop of every axis, and the master
says which drive and why: a lost TPDO (detected in the cycle it was due), a node whose heartbeat
stops (detected once the consumer time has run out), a drive fault (EMCY)."""

from __future__ import annotations

import numpy as np
import pytest
from vrc.controller.master import FaultKind, MasterState
from vrc.controller.model import load_robot
from vrc.controller.servo import ControlLaw, JointReference
from vrc.controller.sim import ServoSim, reference_scenario
from vrc.drives.cia402 import POWERED_STATES, EmcyCode, NmtCommand, State402


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def reference(puma):
    return reference_scenario(puma, 0.7)


def _inject_at(k_fault, action):
    def on_cycle(sim, k, t):
        if k == k_fault:
            action(sim)
    return on_cycle


def _assert_every_axis_stopped(sim, run):
    assert run.final_state is MasterState.STOPPED
    for node_id in sim.master.config.node_ids:
        state = sim.system.node(node_id).state
        assert state not in POWERED_STATES or state is State402.QUICK_STOP_ACTIVE, node_id
    # Controlled: the arm is at rest at the end, not falling or running away.
    assert np.max(np.abs(sim.system.qd)) < 1e-2
    assert np.all(np.isfinite(run.q))


@pytest.mark.parametrize("law", [ControlLaw.DECENTRALIZED, ControlLaw.COMPUTED_TORQUE])
def test_a_lost_tpdo_is_detected_in_the_cycle_it_was_due(puma, reference, law):
    due = []

    def drop(sim):
        due.append(sim.system.time)  # the SYNC about to be sent: its TPDO of node 3 is lost
        sim.system.drop_tpdo(3)

    sim = ServoSim(puma, law)
    run = sim.run(reference, on_cycle=_inject_at(300, drop))
    first = run.faults[0]
    assert first.kind is FaultKind.TPDO_LOST and first.node == 3
    # Seen while decoding the very cycle the TPDO was due in, not one later.
    assert first.time == due[0]
    assert "drive 3" in first.describe() and "TPDO" in first.describe()
    _assert_every_axis_stopped(sim, run)
    sim.close()


def test_a_silent_heartbeat_stops_the_arm_once_the_consumer_time_is_over(puma, reference):
    sim = ServoSim(puma, ControlLaw.COMPUTED_TORQUE)
    run = sim.run(reference, on_cycle=_inject_at(200, lambda s: s.system.stop_heartbeat(5)))
    fault = run.faults[0]
    assert fault.kind is FaultKind.HEARTBEAT_LOST and fault.node == 5
    consumer = sim.master.config.heartbeat_consumer_s
    silent_for = fault.time - sim.master.heartbeats.last(5)
    # Detected in the first cycle after the consumer time ran out, not later.
    assert consumer < silent_for <= consumer + run.profile.cycle_s + 1e-9
    # Node 5 was fine otherwise: nothing else went wrong before the heartbeat check fired.
    assert all(f.node == 5 for f in run.faults)
    _assert_every_axis_stopped(sim, run)
    sim.close()


@pytest.mark.parametrize("law", [ControlLaw.FEEDFORWARD, ControlLaw.PD_GRAVITY])
def test_a_drive_fault_stops_every_axis_and_names_the_drive_and_cause(puma, reference, law):
    sim = ServoSim(puma, law)
    inject = _inject_at(150, lambda s: s.system.inject_fault(4, EmcyCode.MOTOR_TEMPERATURE))
    run = sim.run(reference, on_cycle=inject)
    emcy = [f for f in run.faults if f.kind is FaultKind.EMCY]
    assert emcy and emcy[0].node == 4 and emcy[0].code == EmcyCode.MOTOR_TEMPERATURE
    assert emcy[0].register & 0x08  # temperature bit of the error register
    report = sim.master.fault_report()
    first_line = report.splitlines()[0]
    assert first_line.startswith("drive 4: emergency message 0x4310 (motor temperature)")
    assert sim.system.node(4).state is State402.FAULT
    _assert_every_axis_stopped(sim, run)
    sim.close()


def test_after_a_drive_fault_the_master_recovers_every_axis(puma, reference):
    sim = ServoSim(puma, ControlLaw.DECENTRALIZED)
    inject = _inject_at(50, lambda s: s.system.inject_fault(2, EmcyCode.DC_LINK_OVER_VOLTAGE))
    run = sim.run(reference, on_cycle=inject, stop_after_fault_s=0.1)
    assert run.final_state is MasterState.STOPPED
    sim.master.recover()
    q_here = sim.system.q
    hold = JointReference(q_here, np.zeros(6), np.zeros(6))
    for _ in range(20):
        sim.cycle(hold, hold)
    assert sim.master.state is MasterState.RUNNING and sim.master.faults == []
    assert all(sim.system.node(n).state is State402.OPERATION_ENABLED for n in range(1, 7))
    sim.close()


def test_a_node_leaving_operational_stops_the_arm(puma, reference):
    def stop_node(sim):
        sim.system.node(6).nmt(NmtCommand.STOP)  # e.g. a local reset of its communication

    sim = ServoSim(puma, ControlLaw.COMPUTED_TORQUE)
    run = sim.run(reference, on_cycle=_inject_at(100, stop_node))
    kinds = {(f.kind, f.node) for f in run.faults}
    # Its TPDOs stop at once (lost in the next cycle), and its heartbeat then says STOPPED;
    # the master readmits it to OPERATIONAL so it takes the quick stop like the others.
    assert run.faults[0].kind is FaultKind.TPDO_LOST and run.faults[0].node == 6
    assert (FaultKind.NMT_STATE, 6) in kinds
    nmt = next(f for f in run.faults if f.kind is FaultKind.NMT_STATE)
    assert "STOPPED" in nmt.describe()
    _assert_every_axis_stopped(sim, run)
    sim.close()
