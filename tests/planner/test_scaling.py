"""Dynamic scaling: (a) uniform k recovers a too-fast trajectory so the binding joint just
touches its peak torque; (b) time-optimal parametrization against toppra (reference) with
torque limits verified on 10× denser resampling by the robot's own inverse dynamics."""

from __future__ import annotations

import numpy as np
import pytest
from vrc.planner.errors import InfeasibleError, PlannerError
from vrc.planner.joint import plan_ptp
from vrc.planner.laws import LawLimits, MotionLaw, make_profile
from vrc.planner.scaling import torque_profile, uniform_scaling
from vrc.planner.topp import SplinePath, time_optimal

from tests.planner.conftest import ready, robot


class Limited:
    """A robot view with other peak torques / no friction (same kinematics and inertia)."""

    def __init__(self, base, tau_scale=1.0, friction=True):
        self._base = base
        self.tau_peak = base.tau_peak * tau_scale
        self._friction = friction

    def __getattr__(self, name):
        return getattr(self._base, name)

    def friction(self, qd):
        return self._base.friction(qd) if self._friction else np.zeros_like(qd)

    def inverse_dynamics(self, q, qd, qdd):
        tau = self._base.inverse_dynamics(q, qd, qdd)
        return tau if self._friction else tau - self._base.friction(qd)


def fast_move(r, factor):
    """A PTP whose law is `factor` times faster than the joint limits allow."""
    q0 = ready(r)
    q1 = q0 + np.where(np.arange(r.dof) < 3, 0.8, 1.0)
    seg = plan_ptp(r, q0, q1)
    lim = seg.profile.limits
    fast = make_profile(MotionLaw.TRAPEZOIDAL, 1.0, LawLimits(lim.v * factor, lim.a * factor**2))
    return type(seg)(seg.q0, seg.delta, fast)


@pytest.mark.parametrize("name", ["puma560", "planar2r", "industrial6"])
def test_uniform_scaling_makes_the_binding_joint_touch_its_peak(name):
    r = robot(name)
    seg = fast_move(r, 6.0)
    t = seg.times(1000.0)
    s = seg.sample_many(t)
    before = np.abs(torque_profile(r, s.q, s.qd, s.qdd)) / r.tau_peak
    assert before.max() > 1.0  # deliberately too fast
    k, scaled = uniform_scaling(r, seg)
    assert k > 1.0 and scaled.duration == pytest.approx(k * seg.duration)
    # independent check: full inverse dynamics on the scaled samples at the same grid
    s2 = scaled.sample_many(t * k)
    after = np.abs(torque_profile(r, s2.q, s2.qd, s2.qdd)) / r.tau_peak
    assert after.max() == pytest.approx(1.0, abs=1e-9)
    # and the seed's law τ_k = (τ − g)/k² + g (+ friction at q̇/k) predicts those torques
    g = np.array([r.gravity(q) for q in s.q])
    f = r.friction(s.qd)
    predicted = (torque_profile(r, s.q, s.qd, s.qdd) - g - f) / k**2 + g + r.friction(s.qd / k)
    assert predicted == pytest.approx(torque_profile(r, s2.q, s2.qd, s2.qdd), abs=1e-8)


def test_uniform_scaling_refuses_when_gravity_alone_is_too_much():
    r = Limited(robot("puma560"), tau_scale=0.01)
    with pytest.raises(InfeasibleError, match="gravity"):
        uniform_scaling(r, fast_move(robot("puma560"), 1.0))


def _toppra_duration(r, ss, wp, n_grid):
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ta.setup_logging("WARNING")
    cons = [constraint.JointVelocityConstraint(np.vstack([-r.qd_max, r.qd_max]).T),
            constraint.JointAccelerationConstraint(np.vstack([-r.qdd_max, r.qdd_max]).T),
            constraint.JointTorqueConstraint(r.inverse_dynamics,
                                             np.vstack([-r.tau_peak, r.tau_peak]).T,
                                             np.zeros(r.dof))]
    inst = algo.TOPPRA(cons, ta.SplineInterpolator(ss, wp),
                       gridpoints=np.linspace(0.0, ss[-1], n_grid + 1), solver_wrapper="seidel")
    traj = inst.compute_trajectory(0.0, 0.0)
    return traj.duration


def test_time_optimal_matches_toppra_and_holds_torque_on_dense_resampling():
    base = robot("industrial6")
    rng = np.random.default_rng(11)
    n_grid = 200
    worst_tau, worst_dev, binding = 0.0, 0.0, 0
    for _ in range(20):
        wp = ready(base) + rng.uniform(-0.7, 0.7, (4, 6))
        wp = np.clip(wp, base.q_min + 0.1, base.q_max - 0.1)
        ss = np.linspace(0.0, 1.0, 4)
        # tight torques make the torque constraint active; no friction for the comparison
        r = Limited(base, tau_scale=0.35, friction=False)
        path = SplinePath(ss, wp)
        seg = time_optimal(r, path, n_grid)
        ref = _toppra_duration(r, ss, wp, n_grid)
        worst_dev = max(worst_dev, abs(seg.duration / ref - 1.0))
        ts = np.linspace(0.0, seg.duration, 10 * n_grid + 1)
        s = seg.sample_many(ts)
        ratio = np.abs(torque_profile(r, s.q, s.qd, s.qdd)) / r.tau_peak
        worst_tau = max(worst_tau, ratio.max())
        binding += ratio.max() > 0.98
    assert worst_dev < 0.02, worst_dev
    assert worst_tau < 1.005, worst_tau
    assert binding >= 10  # the torque limits really shaped most of these paths


def test_time_optimal_with_friction_keeps_torque_and_velocity():
    base = robot("industrial6")
    r = Limited(base, tau_scale=0.35)
    rng = np.random.default_rng(3)
    wp = np.clip(ready(base) + rng.uniform(-0.7, 0.7, (4, 6)), base.q_min, base.q_max)
    seg = time_optimal(r, SplinePath(np.linspace(0.0, 1.0, 4), wp), 300)
    s = seg.sample_many(np.linspace(0.0, seg.duration, 3001))
    tau = torque_profile(r, s.q, s.qd, s.qdd)  # friction (viscous + Coulomb) included
    assert (np.abs(tau) / r.tau_peak).max() < 1.005
    assert (np.abs(s.qd) / r.qd_max).max() < 1.005
    assert s.q[-1] == pytest.approx(wp[-1], abs=1e-9) and s.qd[-1] == pytest.approx(0, abs=1e-9)
    # without the torque constraints it can only be faster
    free = time_optimal(r, SplinePath(np.linspace(0.0, 1.0, 4), wp), 300, use_torque=False)
    assert free.duration <= seg.duration * (1 + 1e-9)


def test_time_optimal_rejects_impossible_paths():
    r = Limited(robot("puma560"), tau_scale=0.01)
    q0 = ready(robot("puma560"))
    path = SplinePath(np.array([0.0, 1.0]), np.array([q0, q0 + 0.2]))
    with pytest.raises(PlannerError):
        time_optimal(r, path, 50)


def test_uniform_scaling_speeds_up_a_slow_trajectory():
    r = robot("puma560")
    slow = fast_move(r, 0.2)
    k, scaled = uniform_scaling(r, slow)
    assert k < 1.0
    s = scaled.sample_many(scaled.times(1000.0))
    ratio = np.abs(torque_profile(r, s.q, s.qd, s.qdd)) / r.tau_peak
    assert ratio.max() == pytest.approx(1.0, abs=1e-3)


def test_time_optimal_on_a_slowed_linear_move_stays_on_the_line_and_is_faster():
    from vrc.planner.cartesian import plan_cartesian
    from vrc.planner.request import Interpolation, Move
    from vrc.planner.segment import JointState

    r = robot("puma560")
    q0 = ready(r)
    t0 = r.fk(q0)
    t1 = t0.copy()
    t1[:3, 3] += (-0.15, 0.1, 0.05)
    move = Move(Interpolation.LINEAR, t1, lin_spd=3.0, lin_acc=30.0)
    seg = plan_cartesian(r, move, JointState(q0))
    assert seg.slowdown > 1.0  # the uniform slowdown is conservative...
    opt = time_optimal(r, seg.as_path(), 400)
    assert opt.duration < seg.duration  # ...the time-optimal one is not
    s = opt.sample_many(np.linspace(0.0, opt.duration, 2001))
    p = np.array([r.fk(q)[:3, 3] for q in s.q])
    d = (t1[:3, 3] - t0[:3, 3]) / np.linalg.norm(t1[:3, 3] - t0[:3, 3])
    rel = p - t0[:3, 3]
    assert np.linalg.norm(rel - (rel @ d)[:, None] * d, axis=1).max() < 1e-6
    assert s.pose[:, :3, 3] == pytest.approx(p, abs=1e-6)
    assert (np.abs(s.qd) / r.qd_max).max() < 1.005
