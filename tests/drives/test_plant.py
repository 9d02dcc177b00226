"""The plant on puma560's true dynamics: brakes, constrained dynamics checked with the model's
independent inverse dynamics, gravity hold in CSP, determinism of two lock-step runs."""

import struct

import numpy as np
import pytest
from vrc.controller.model import load_robot
from vrc.drives import ConfigurationError, Plant
from vrc.drives.cia402 import State402

from tests.drives.helpers import lockstep_system, robot_params

Q0 = np.array([0.1, 0.4, -0.6, 0.2, 0.3, -0.1])


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


def test_partially_locked_joints_obey_constrained_dynamics(puma):
    plant = Plant(puma, Q0, 1e-4, qd0=np.array([0.3, -0.2, 0.1, 0.5, -0.4, 0.2]))
    locked = np.array([False, True, False, False, True, False])
    tau = np.array([5.0, 0.0, -3.0, 1.0, 0.0, 0.5])
    q_before = plant.q.copy()
    plant.step(tau, locked, False, True)
    qdd = plant.qdd
    assert np.all(qdd[locked] == 0.0) and np.all(plant.qd[locked] == 0.0)
    qd_locked = np.where(locked, 0.0, [0.3, -0.2, 0.1, 0.5, -0.4, 0.2])
    # oracle: the free joints' torques reproduce tau through the model's inverse dynamics
    tau_id = puma.inverse_dynamics(q_before, qd_locked, qdd)
    np.testing.assert_allclose(tau_id[~locked], tau[~locked], atol=1e-9)


def test_free_plant_matches_forward_dynamics(puma):
    plant = Plant(puma, Q0, 1e-4)
    tau = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    plant.step(tau, np.zeros(6, bool), False, False)
    np.testing.assert_allclose(puma.inverse_dynamics(Q0, np.zeros(6), plant.qdd), tau, atol=1e-9)
    np.testing.assert_allclose(plant.q, Q0 + 1e-8 * plant.qdd)  # semi-implicit Euler


def test_brakes_hold_the_arm_against_gravity(rig, puma):
    system, _ = rig(robot_params(puma), puma, Q0)
    system.power_on()
    system.advance(0.5)
    np.testing.assert_array_equal(system.q, Q0)
    assert system.snapshot().brakes == (True,) * 6


def test_csp_holds_position_against_gravity(rig, puma):
    system, master = rig(robot_params(puma), puma, Q0)
    system.power_on()
    master.nmt(0x01)
    for n in range(1, 7):
        master.enable(n, 8)
    targets = system.scaling.to_counts(Q0)
    for _ in range(300):
        master.sync()
        for n in range(1, 7):
            master.send(0x200 + n, struct.pack("<Hih", 0x0F, int(targets[n - 1]), 0))
        system.advance(0.004)
    # the velocity PI integrates the gravity load away: no steady-state error beyond a count
    err = np.abs(system.q - Q0) * system.scaling.counts_per_rad
    assert np.all(err <= 1.5), err
    assert all(s is State402.OPERATION_ENABLED for s in system.snapshot().states)


def _run(puma):
    system, master, b1, b2 = lockstep_system(robot_params(puma), puma, Q0)
    log = []
    b2.hub.add_listener(lambda m: log.append((m.timestamp, m.arbitration_id, bytes(m.data))))
    system.power_on()
    master.nmt(0x01)
    for n in range(1, 7):
        master.enable(n, 8)
    q_trace = []
    for k in range(100):
        master.sync()
        q = Q0 + 0.05 * np.sin(0.05 * k)
        targets = system.scaling.to_counts(q)
        for n in range(1, 7):
            master.send(0x200 + n, struct.pack("<Hih", 0x0F, int(targets[n - 1]), 0))
        system.advance(0.004)
        q_trace.append(system.q)
    b1.shutdown()
    b2.shutdown()
    return log, np.array(q_trace)


def test_two_lockstep_runs_are_identical(puma):
    log1, q1 = _run(puma)
    log2, q2 = _run(puma)
    assert log1 == log2 and len(log1) > 1300
    assert np.array_equal(q1, q2)  # bit-identical


def test_bad_configuration_is_a_drive_error(rig, puma):
    params = robot_params(puma)
    with pytest.raises(ConfigurationError):
        rig(params, puma, np.zeros(5))
    with pytest.raises(ConfigurationError):
        rig(params[:2], puma, np.zeros(2), node_ids=[1, 1])
    system, _ = rig(params, puma, Q0)
    with pytest.raises(ConfigurationError):
        system.advance(0.0011)
    with pytest.raises(ConfigurationError):
        system.node(42)
