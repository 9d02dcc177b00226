"""The four servo laws on puma560 through the whole lock-step stack (law → CANopen master →
bus → emulated CiA 402 drives → plant), against seed 001's statements:

* computed torque with an exact model has the smallest error (max ≤ 1e-3 rad), and an initial
  error decays as the solution of ë + K_D ė + K_P e = 0;
* the decentralized law's error due to the coupled, nonlinear part of the dynamics falls as the
  gear ratio rises (the disturbance is divided by the reduction ratio);
* PD + gravity compensation settles at a set point with zero steady-state error, plain PD stops
  where K_P e = g(q_d − e);
* with 20 % mass error in the controller's model computed torque stays bounded.

The reference trajectory moves every axis out and back at 70 % of its velocity and acceleration
limits (:func:`controller.sim.reference_scenario`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import fsolve
from vrc.controller.master import MasterState
from vrc.controller.model import Robot, load_robot, load_spec
from vrc.controller.servo import (
    JOINT_LAWS,
    ControlLaw,
    CycloidTrajectory,
    FrictionCompensation,
    PdGravityLaw,
)
from vrc.controller.sim import ServoSim, reference_scenario


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def reference(puma):
    return reference_scenario(puma, 0.7)


def _run(robot, law, reference, **kw):
    sim = ServoSim(robot, law, **kw)
    try:
        return sim.run(reference)
    finally:
        sim.close()


@pytest.fixture(scope="module")
def table(puma, reference):
    return {law: _run(puma, law, reference) for law in JOINT_LAWS}


def test_every_law_completes_the_motion_without_fault(table, reference):
    for law, run in table.items():
        assert run.faults == (), law
        assert run.final_state is MasterState.RUNNING
        assert run.t[-1] >= reference.duration


def test_computed_torque_has_the_smallest_error_within_a_milliradian(table):
    ct = table[ControlLaw.COMPUTED_TORQUE].stats
    assert ct.max_all <= 1e-3
    for law, run in table.items():
        if law is not ControlLaw.COMPUTED_TORQUE:
            assert run.stats.max_all > ct.max_all, law
            assert run.stats.rms_all > ct.rms_all, law


def test_feedforward_beats_plain_independent_joint_control(table):
    # The feed-forward removes the P loop's velocity lag and most of the inertial torque.
    dec, ff = table[ControlLaw.DECENTRALIZED].stats, table[ControlLaw.FEEDFORWARD].stats
    assert ff.rms_all < 0.2 * dec.rms_all


def test_decentralized_lag_is_velocity_over_position_gain(table, puma):
    # P position loop without velocity feed-forward: following error ≈ q̇ / K_pos (motor and
    # joint side alike), so at the velocity peak it is 0.7 · q̇_max / K_pos.
    run = table[ControlLaw.DECENTRALIZED]
    expected = 0.7 * puma.qd_max / puma.gains.pos_kp
    np.testing.assert_allclose(run.stats.max, expected, rtol=0.1)


def test_computed_torque_error_obeys_the_second_order_error_law(puma):
    # Start 5 mrad off a resting reference: with the exact model the error must follow
    # e(t) = e0 (1 + ω t) exp(−ω t), the critically damped solution for K_P = ω², K_D = 2ω.
    # The seed's premise is a perfect compensation of the nonlinear terms; Coulomb friction at
    # q̇ → 0 cannot be compensated exactly (it sticks), so plant and model are frictionless here.
    kp, kd = puma.gains.ct_kp, puma.gains.ct_kd
    omega = np.sqrt(kp)
    np.testing.assert_allclose(kd, 2 * omega)  # the robot file's gains are critically damped
    q_ref = (puma.q_min + puma.q_max) / 2
    e0 = 0.005 * np.array([1, -1, 1, -1, 1, -1])
    hold = CycloidTrajectory(q_ref, np.zeros(6), np.ones(6), dwell=0.0)
    smooth = puma.frictionless()
    sim = ServoSim(puma, ControlLaw.COMPUTED_TORQUE, plant=smooth, model=smooth)
    sim.start(q_ref - e0)
    run = sim.run(hold, extra_s=0.3)
    sim.close()
    t = run.t[:, None]
    # The set-point acts from the first cycle's RPDO, i.e. one cycle after t = 0.
    tt = np.maximum(t - run.profile.cycle_s, 0.0)
    predicted = e0 * (1 + omega * tt) * np.exp(-omega * tt)
    assert np.max(np.abs(run.error - predicted)) < 0.05 * 0.005
    # And over the transient (first 150 ms) the residual of ë + K_D ė + K_P e, by finite
    # differences of the measured error, is small next to its terms. (The encoder step,
    # 1.5 µrad, makes the second difference noisy: a few rad/s² at 1 ms.)
    dt = run.profile.cycle_s
    e = run.error
    ed = np.gradient(e, dt, axis=0)
    edd = np.gradient(ed, dt, axis=0)
    window = slice(5, 150)
    residual = (edd + kd * ed + kp * e)[window]
    scale = np.sqrt(np.mean((kp * e[window]) ** 2))
    assert np.sqrt(np.mean(residual**2)) < 0.2 * scale


@pytest.mark.parametrize("law", JOINT_LAWS)
def test_default_gains_give_a_well_damped_step_response(puma, law):
    # A 10 mrad set-point step on every axis with the robot file's gains, on the arm with its
    # friction: no real overshoot, settled to 2 % within half a second. (The torque laws get
    # there because they compensate friction at the reference velocity q̇_d + (K_P/K_D) e;
    # at q̇_d alone Coulomb friction would hold them milliradians short, see FrictionCompensation.)
    q_set = (puma.q_min + puma.q_max) / 2
    step = 0.01
    sim = ServoSim(puma, law)
    sim.start(q_set - step)
    run = sim.run(CycloidTrajectory(q_set, np.zeros(6), np.full(6, 0.3), dwell=0.0), extra_s=0.0)
    sim.close()
    e = run.error
    assert np.all(e[0] == pytest.approx(step, abs=1e-5))
    assert np.max(-e) < 0.02 * step  # overshoot below 2 %
    late = run.t >= 0.5
    assert np.max(np.abs(e[late])) < 0.02 * step


class _DecoupledPlant:
    """Seed 001's nominal subsystem: each joint a constant inertia (the diagonal of B at the start
    pose, rotor inertia included) with the joint's own friction, no coupling, no gravity."""

    def __init__(self, robot, q0):
        self.robot = robot
        self.b = np.diagonal(robot.mass_matrix(q0)).copy()

    def forward_dynamics(self, q, qd, tau):
        return (tau - self.robot.friction(qd)) / self.b

    def mass_matrix(self, q):
        return np.diag(self.b)


def test_decentralized_coupling_error_falls_as_the_gear_ratio_rises(reference):
    spec = load_spec("puma560")
    q0 = reference.sample(0.0).q
    coupling = []
    for scale in (0.5, 1.0, 2.0):
        joints = tuple(dataclasses.replace(j, gear_ratio=j.gear_ratio * scale) for j in spec.joints)
        robot = Robot(dataclasses.replace(spec, joints=joints))
        full = _run(robot, ControlLaw.DECENTRALIZED, reference)
        nominal = _run(robot, ControlLaw.DECENTRALIZED, reference, plant=_DecoupledPlant(robot, q0))
        assert full.faults == () and nominal.faults == ()
        # What the coupled, nonlinear part of the arm adds to the error of the same loops.
        coupling.append(np.sqrt(np.mean((full.error - nominal.error) ** 2)))
    # The disturbance is divided by k_r at the motor and the motor error again by k_r at the
    # joint: at least a factor 2 per doubling of the ratio (about 4 is seen).
    assert coupling[0] > 2 * coupling[1] > 4 * coupling[2] > 0


def test_pd_gravity_settles_with_zero_error_and_plain_pd_does_not(puma):
    # Seed 001's theorem is for a rigid arm without friction: Coulomb friction would leave a
    # dead band of f_c / K_P, so the plant here is the frictionless arm.
    plant = puma.frictionless()
    q_set = (puma.q_min + puma.q_max) / 2 + np.array([0.2, -0.3, 0.2, 0.3, -0.4, 0.5])
    hold = CycloidTrajectory(q_set, np.zeros(6), np.full(6, 0.3), dwell=0.0)
    g = puma.gains
    finals = {}
    for gravity in (True, False):
        law = PdGravityLaw(puma, g.pd_kp, g.pd_kd, gravity=gravity,
                           friction=FrictionCompensation.NONE)  # the seed's law exactly
        sim = ServoSim(puma, ControlLaw.PD_GRAVITY, plant=plant, servo=law)
        sim.start(q_set - 0.05)
        run = sim.run(hold, extra_s=1.0)
        sim.close()
        assert run.faults == ()
        finals[gravity] = run.error[-50:]
    with_g, without = finals[True], finals[False]
    assert np.max(np.abs(with_g)) < 1e-4  # encoder and ‰-torque quantization only
    e_star = fsolve(lambda e: g.pd_kp * e - puma.gravity(q_set - e), np.zeros(6))
    np.testing.assert_allclose(without[-1], e_star, atol=2e-4)
    assert np.max(np.abs(e_star)) > 5e-3  # gravity-loaded joints really sag
    assert np.ptp(without, axis=0).max() < 1e-4  # and it is a steady state


def test_computed_torque_with_twenty_percent_mass_error_stays_bounded(puma, reference, table):
    run = _run(puma, ControlLaw.COMPUTED_TORQUE, reference, model=puma.perturbed(1.2))
    assert run.faults == ()
    exact = table[ControlLaw.COMPUTED_TORQUE].stats.max_all
    # Bounded: larger than with the exact model, but a few milliradians at most; once the
    # reference rests, the offset left by the 20 % gravity excess shrinks (the friction term at
    # q̇_d + Λe pushes it towards zero) and never grows.
    assert exact < run.stats.max_all < 5e-3
    tail = np.abs(run.error[-50:])
    assert np.all(tail[-1] <= tail[0] + 1e-6)
    assert np.max(tail[-1]) < 0.3 * run.stats.max_all


def test_two_lock_step_runs_are_identical(puma):
    ref = reference_scenario(puma, 0.5)
    short = CycloidTrajectory(ref.start, ref.distance / 4, ref.period / 2, dwell=0.0)

    def traced_run():
        sim = ServoSim(puma, ControlLaw.COMPUTED_TORQUE)
        sim.start(short.sample(0.0).q)
        frames = []
        sim.master.bus.hub.add_listener(
            lambda m: frames.append((m.timestamp, m.arbitration_id, bytes(m.data))))
        run = sim.run(short)
        sim.close()
        return run, frames

    (a, frames_a), (b, frames_b) = traced_run(), traced_run()
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
    assert np.array_equal(a.tau, b.tau)
    # Every frame on the bus, with its (virtual) time stamp, bit for bit.
    assert len(frames_a) > 13 * len(a.t) // 2 and frames_a == frames_b
