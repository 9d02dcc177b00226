"""Servo laws against the closed-form planar 2R dynamics of seed 001 (B, C, g written out in the
lecture), integrated in continuous time with scipy, so the laws' algebra is checked without the
bus: computed torque leaves ë + K_D ė + K_P e = 0, PD + gravity reaches zero steady-state error,
plain PD stops where K_P e = g(q_d − e)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve
from vrc.controller.servo import (
    JOINT_LAWS,
    ComputedTorqueLaw,
    ControlLaw,
    FrictionCompensation,
    JointFeedback,
    JointReference,
    PdGravityLaw,
    ServoError,
    SetpointKind,
    make_law,
)

G = 9.81


class Seed2R:
    """Seed 001's 2-dof planar arm: masses m, lengths a, c.o.g. distances l, inertias I."""

    dof = 2

    def __init__(self, m=(3.0, 2.0), a=(0.5, 0.4), l=(0.25, 0.2), inertia=(0.08, 0.04)):
        self.m1, self.m2 = m
        self.a1, self.a2 = a
        self.l1, self.l2 = l
        self.I1, self.I2 = inertia
        self.gains = SimpleNamespace(
            ct_kp=np.array([400.0, 400.0]),
            ct_kd=np.array([40.0, 40.0]),
            pd_kp=np.array([200.0, 80.0]),
            pd_kd=np.array([20.0, 8.0]),
        )

    def mass_matrix(self, q):
        c2 = np.cos(q[1])
        m2, a1, l1, l2 = self.m2, self.a1, self.l1, self.l2
        b11 = self.m1 * l1**2 + self.I1 + m2 * a1**2 + m2 * l2**2 + 2 * m2 * a1 * l2 * c2 + self.I2
        b12 = m2 * l2**2 + m2 * a1 * l2 * c2 + self.I2
        b22 = m2 * l2**2 + self.I2
        return np.array([[b11, b12], [b12, b22]])

    def coriolis_matrix(self, q, qd):
        h = self.m2 * self.a1 * self.l2 * np.sin(q[1])
        return np.array([[-2 * h * qd[1], -h * qd[0]], [h * qd[0], 0.0]])

    def gravity(self, q):
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        g2 = self.m2 * G * self.l2 * c12
        return np.array([(self.m1 * self.l1 + self.m2 * self.a1) * G * c1 + g2, g2])

    def friction(self, qd):
        return np.zeros(2)

    def inverse_dynamics(self, q, qd, qdd):
        return self.mass_matrix(q) @ qdd + self.coriolis_matrix(q, qd) @ qd + self.gravity(q)

    def forward_dynamics(self, q, qd, tau):
        rhs = tau - self.coriolis_matrix(q, qd) @ qd - self.gravity(q)
        return np.linalg.solve(self.mass_matrix(q), rhs)


def _simulate(plant, law, reference, q0, qd0, t_end):
    """Continuous-time closed loop: the law is evaluated at every integrator step."""

    def rhs(t, x):
        q, qd = x[:2], x[2:]
        cmd = law.update(reference(t), JointFeedback(q, qd))
        return np.concatenate([qd, plant.forward_dynamics(q, qd, cmd.torque)])

    return solve_ivp(rhs, (0.0, t_end), np.concatenate([q0, qd0]), rtol=1e-10, atol=1e-12,
                     dense_output=True)


def _sine_reference(t):
    w = np.array([2.0, 3.0])
    return JointReference(
        np.array([0.3, -0.5]) + 0.4 * np.sin(w * t),
        0.4 * w * np.cos(w * t),
        -0.4 * w**2 * np.sin(w * t),
    )


def test_computed_torque_error_obeys_second_order_law():
    robot = Seed2R()
    kp, kd = np.array([100.0, 64.0]), np.array([12.0, 16.0])  # one underdamped, one critical
    law = ComputedTorqueLaw(robot, kp, kd)
    r0 = _sine_reference(0.0)
    e0, ed0 = np.array([0.05, -0.03]), np.array([0.0, 0.2])
    sol = _simulate(robot, law, _sine_reference, r0.q - e0, r0.qd - ed0, 1.0)
    # Oracle: the linear error system ë + K_D ė + K_P e = 0 integrated on its own.
    err = solve_ivp(
        lambda t, x: np.concatenate([x[2:], -kd * x[2:] - kp * x[:2]]),
        (0.0, 1.0), np.concatenate([e0, ed0]), rtol=1e-11, atol=1e-13, dense_output=True,
    )
    for t in np.linspace(0.0, 1.0, 21):
        e = _sine_reference(t).q - sol.sol(t)[:2]
        np.testing.assert_allclose(e, err.sol(t)[:2], atol=1e-7)


def test_computed_torque_with_exact_model_tracks_from_zero_error():
    robot = Seed2R()
    law = make_law(ControlLaw.COMPUTED_TORQUE, robot)
    r0 = _sine_reference(0.0)
    sol = _simulate(robot, law, _sine_reference, r0.q, r0.qd, 2.0)
    t = np.linspace(0, 2, 50)
    e = np.array([_sine_reference(ti).q for ti in t]) - sol.sol(t)[:2].T
    assert np.max(np.abs(e)) < 1e-6


def test_computed_torque_friction_term_follows_the_selected_velocity():
    robot = Seed2R()

    def friction(qd):
        return 0.5 * qd + 0.1 * np.sign(qd)

    # The model's inverse dynamics includes friction(q̇), like controller.model.Robot's.
    rigid = robot.inverse_dynamics
    robot.friction = friction
    robot.inverse_dynamics = lambda q, qd, qdd: rigid(q, qd, qdd) + friction(qd)
    ref = _sine_reference(0.1)
    fb = JointFeedback(ref.q + 0.01, np.array([1.0, -2.0]))
    v = ref.qdd + 3.0 * (ref.qd - fb.qd) + 2.0 * (ref.q - fb.q)
    base = rigid(fb.q, fb.qd, v)
    rate = 2.0 / 3.0  # K_P / K_D
    expected = {
        FrictionCompensation.NONE: base,
        FrictionCompensation.MEASURED: base + friction(fb.qd),
        FrictionCompensation.DESIRED: base + friction(ref.qd),
        FrictionCompensation.REFERENCE: base + friction(ref.qd + rate * (ref.q - fb.q)),
    }
    for mode, tau in expected.items():
        law = ComputedTorqueLaw(robot, [2.0, 2.0], [3.0, 3.0], friction=mode)
        np.testing.assert_allclose(law.update(ref, fb).torque, tau, rtol=1e-12)


def test_pd_gravity_settles_at_zero_error_and_plain_pd_does_not():
    robot = Seed2R()
    kp, kd = robot.gains.pd_kp, robot.gains.pd_kd
    qd_set = np.array([0.4, 0.6])

    def hold(t):
        return JointReference(qd_set, np.zeros(2), np.zeros(2))

    q0 = np.array([-0.2, 0.1])
    for gravity in (True, False):
        law = PdGravityLaw(robot, kp, kd, gravity=gravity, friction=FrictionCompensation.NONE)
        sol = _simulate(robot, law, hold, q0, np.zeros(2), 8.0)
        e_final = qd_set - sol.y[:2, -1]
        if gravity:
            assert np.max(np.abs(e_final)) < 1e-6
        else:
            # Oracle: at rest the PD torque balances gravity, K_P e = g(q_d − e).
            e_star = fsolve(lambda e: kp * e - robot.gravity(qd_set - e), np.zeros(2))
            np.testing.assert_allclose(e_final, e_star, atol=1e-6)
            assert np.min(np.abs(e_star)) > 1e-2


def test_feedforward_is_gravity_plus_diagonal_inertia_of_the_reference():
    robot = Seed2R()
    law = make_law("feedforward", robot)
    ref = JointReference(np.array([0.3, 1.1]), np.array([0.5, -0.7]), np.array([2.0, -3.0]))
    cmd = law.update(ref, JointFeedback(np.zeros(2), np.zeros(2)))
    c2 = np.cos(1.1)
    r = robot
    b11 = r.m1 * r.l1**2 + r.I1 + r.m2 * (r.a1**2 + r.l2**2 + 2 * r.a1 * r.l2 * c2) + r.I2
    b22 = r.m2 * r.l2**2 + r.I2
    g1 = (r.m1 * r.l1 + r.m2 * r.a1) * G * np.cos(0.3) + r.m2 * G * r.l2 * np.cos(1.4)
    g2 = r.m2 * G * r.l2 * np.cos(1.4)
    np.testing.assert_allclose(cmd.torque, [g1 + b11 * 2.0, g2 - b22 * 3.0], rtol=1e-12)
    np.testing.assert_array_equal(cmd.velocity_offset, ref.qd)
    np.testing.assert_array_equal(cmd.position, ref.q)
    assert cmd.kind is SetpointKind.POSITION


def test_decentralized_streams_the_reference_position_only():
    law = make_law(ControlLaw.DECENTRALIZED, Seed2R())
    ref = _sine_reference(0.3)
    cmd = law.update(ref, JointFeedback(np.ones(2), np.ones(2)))
    np.testing.assert_array_equal(cmd.position, ref.q)
    assert not cmd.torque.any() and not cmd.velocity_offset.any()


def test_law_names_and_setpoint_kinds():
    assert {law.value for law in ControlLaw} == {
        "decentralized", "feedforward", "pd-gravity", "computed-torque", "cartesian", "hybrid",
        "parallel"}
    assert [law for law in ControlLaw if law.is_joint_space] == list(JOINT_LAWS)
    assert ControlLaw.parse("pd-gravity").setpoint is SetpointKind.TORQUE
    assert ControlLaw.DECENTRALIZED.setpoint is SetpointKind.POSITION
    with pytest.raises(ServoError, match="computed-torque"):
        ControlLaw.parse("pid")


@pytest.mark.parametrize("bad", [[1.0], [1.0, -2.0], [np.nan, 1.0]])
def test_bad_gains_are_rejected_with_a_message(bad):
    with pytest.raises(ServoError, match="kp"):
        PdGravityLaw(Seed2R(), bad, [1.0, 1.0])


def test_torque_law_without_gains_is_a_servo_error():
    robot = Seed2R()
    del robot.gains
    with pytest.raises(ServoError, match="gains"):
        make_law("computed-torque", robot)


def test_pd_gravity_friction_term_is_the_model_friction_at_the_reference_velocity():
    robot = Seed2R()
    robot.friction = lambda qd: 0.5 * qd + 0.1 * np.tanh(qd / 1e-3)
    kp, kd = np.array([200.0, 80.0]), np.array([20.0, 8.0])
    ref = JointReference(np.array([0.3, 0.1]), np.array([0.0, 0.2]), np.zeros(2))
    fb = JointFeedback(np.array([0.29, 0.1]), np.array([0.01, 0.0]))
    plain = PdGravityLaw(robot, kp, kd, friction=FrictionCompensation.NONE).update(ref, fb)
    comp = PdGravityLaw(robot, kp, kd).update(ref, fb)  # default: REFERENCE
    v_r = ref.qd + kp / kd * (ref.q - fb.q)
    np.testing.assert_allclose(comp.torque - plain.torque, robot.friction(v_r), rtol=1e-12)
    np.testing.assert_allclose(
        plain.torque, kp * (ref.q - fb.q) + kd * (ref.qd - fb.qd) + robot.gravity(fb.q))


@pytest.mark.parametrize("mode", list(FrictionCompensation))
def test_computed_torque_fast_path_equals_the_general_one_on_the_real_model(mode):
    # controller.model.Robot offers rnea + armature: the law then skips friction(q̇); the
    # torque must be the same as through inverse_dynamics (which includes friction(q̇)).
    from vrc.controller.model import load_robot

    robot = load_robot("puma560")

    class OnlyProtocol:  # the same model seen through the narrow ServoModel protocol only
        dof = robot.dof
        inverse_dynamics = staticmethod(robot.inverse_dynamics)
        mass_matrix = staticmethod(robot.mass_matrix)
        gravity = staticmethod(robot.gravity)
        friction = staticmethod(robot.friction)

    g = robot.gains
    fast = ComputedTorqueLaw(robot, g.ct_kp, g.ct_kd, friction=mode)
    general = ComputedTorqueLaw(OnlyProtocol(), g.ct_kp, g.ct_kd, friction=mode)
    assert fast._rigid is not None and general._rigid is None
    ref = JointReference(np.full(6, 0.2), np.linspace(-1, 1, 6), np.linspace(2, -2, 6))
    fb = JointFeedback(np.full(6, 0.199), np.linspace(-0.9, 1.1, 6))
    np.testing.assert_allclose(fast.update(ref, fb).torque, general.update(ref, fb).torque,
                               rtol=1e-10, atol=1e-10)
