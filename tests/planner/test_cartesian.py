"""LINEAR / CIRCULAR paths: geometry on 1 kHz samples (via the robot's own FK), orientation
interpolation against scipy, joint limits, automatic slowing, planning errors, moving starts."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from vrc.planner.cartesian import plan_cartesian
from vrc.planner.errors import (
    DegenerateArcError,
    JointLimitError,
    PlannerError,
    SingularityError,
    UnreachableError,
)
from vrc.planner.joint import plan_ptp
from vrc.planner.laws import MotionLaw
from vrc.planner.request import Interpolation, Move, OrientationType, SpeedOption
from vrc.planner.segment import JointState

from tests.planner.conftest import ready, robot

TOL = 1 + 1e-6
RATE = 1000.0
OFFSETS = [((-0.12, 0.08, 0.05), (0.2, -0.1, 0.25)), ((0.05, -0.1, -0.08), (-0.3, 0.1, 0.0)),
           ((0.0, 0.15, 0.0), (0.0, 0.0, 0.0))]


def target(r, q0, dp, rv):
    t0 = r.fk(q0)
    t1 = t0.copy()
    t1[:3, 3] += np.array(dp) if r.dof >= 6 else np.array([dp[0], dp[1], 0.0])
    if r.dof >= 6:
        t1[:3, :3] = Rotation.from_rotvec(rv).as_matrix() @ t0[:3, :3]
    return t0, t1


def tcp_positions(r, q):
    return np.array([r.fk(x)[:3, 3] for x in q])


def assert_joint_limits(r, s):
    assert np.abs(s.qd).max(axis=0) == pytest.approx(np.abs(s.qd).max(axis=0))
    assert np.all(np.abs(s.qd).max(axis=0) <= r.qd_max * TOL)
    assert np.all(np.abs(s.qdd).max(axis=0) <= r.qdd_max * TOL)
    # finite differences of the sampled velocity agree with the acceleration bound
    assert np.all(np.abs(np.diff(s.qd, axis=0)).max(axis=0) <= r.qdd_max / RATE * TOL)


@pytest.mark.parametrize("name", ["puma560", "planar2r", "industrial6"])
@pytest.mark.parametrize("law", [MotionLaw.TRAPEZOIDAL, MotionLaw.JERK_LIMITED])
def test_linear_stays_on_its_line_and_ends_exactly(name, law):
    r = robot(name)
    q0 = ready(r)
    for dp, rv in OFFSETS:
        t0, t1 = target(r, q0, dp, rv)
        seg = plan_cartesian(r, Move(Interpolation.LINEAR, t1, law=law), JointState(q0))
        s = seg.sample_many(seg.times(RATE))
        p = tcp_positions(r, s.q)
        d = (t1[:3, 3] - t0[:3, 3]) / np.linalg.norm(t1[:3, 3] - t0[:3, 3])
        rel = p - t0[:3, 3]
        off_line = rel - (rel @ d)[:, None] * d
        assert np.linalg.norm(off_line, axis=1).max() < 1e-6
        assert np.all(np.diff(rel @ d) >= -1e-9)  # monotone along the line
        # orientation (and position) exact at both ends, via the robot's own FK
        rows = slice(0, 4) if r.dof >= 6 else slice(0, 3)
        assert r.fk(s.q[0])[:3, :][rows] == pytest.approx(t0[:3, :][rows], abs=1e-12)
        end = r.fk(s.q[-1])
        assert end[:3, 3] == pytest.approx(t1[:3, 3], abs=1e-9)
        if r.dof >= 6:
            assert end[:3, :3] == pytest.approx(t1[:3, :3], abs=1e-9)
        # the commanded pose in the samples is the path's, and the TCP speed never exceeds it
        assert s.pose[:, :3, 3] == pytest.approx(p, abs=1e-6)
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1) * RATE
        assert speed.max() <= 0.5 * (1 + 1e-3)
        assert_joint_limits(r, s)


@pytest.mark.parametrize("kind", list(OrientationType))
def test_orientation_interpolation(kind):
    r = robot("puma560")
    q0 = ready(r)
    t0, t1 = target(r, q0, (-0.05, 0.05, 0.02), (0.4, -0.2, 0.3))
    seg = plan_cartesian(r, Move(Interpolation.LINEAR, t1, orientation=kind), JointState(q0))
    s = seg.sample_many(seg.times(100.0))
    rots = np.array([r.fk(q)[:3, :3] for q in s.q])
    sigma = np.linalg.norm(s.pose[:, :3, 3] - t0[:3, 3], axis=1) / np.linalg.norm(
        t1[:3, 3] - t0[:3, 3])
    if kind is OrientationType.RS_WORLD:
        # a single rotation about a fixed world axis: rotvec(R R0ᵀ) = σ·rotvec(R1 R0ᵀ)
        phi = Rotation.from_matrix(t1[:3, :3] @ t0[:3, :3].T).as_rotvec()
        got = Rotation.from_matrix(rots @ t0[:3, :3].T).as_rotvec()
        assert got == pytest.approx(sigma[:, None] * phi, abs=1e-7)
    else:
        e0 = Rotation.from_matrix(t0[:3, :3]).as_euler("ZYZ")
        e1 = Rotation.from_matrix(t1[:3, :3]).as_euler("ZYZ")
        got = Rotation.from_matrix(rots).as_euler("ZYZ")
        assert got == pytest.approx(e0 + sigma[:, None] * (e1 - e0), abs=1e-7)


def _circumcentre(a, b, c):
    # independent: the centre is equidistant from a, b, c and lies in their plane
    n = np.cross(b - a, c - a)
    m = np.array([b - a, c - a, n])
    rhs = np.array([(b @ b - a @ a) / 2, (c @ c - a @ a) / 2, n @ a])
    return np.linalg.solve(m, rhs)


@pytest.mark.parametrize("name", ["puma560", "industrial6", "planar2r"])
def test_circular_stays_on_its_circle_through_the_via_point(name):
    r = robot(name)
    q0 = ready(r)
    t0 = r.fk(q0)
    via, end = t0.copy(), t0.copy()
    if r.dof >= 6:
        via[:3, 3] += (0.08, 0.08, 0.04)
        end[:3, 3] += (0.0, 0.16, 0.0)
        end[:3, :3] = Rotation.from_rotvec((0.0, 0.0, 0.3)).as_matrix() @ t0[:3, :3]
    else:
        via[:3, 3] += (-0.1, 0.1, 0.0)
        end[:3, 3] += (-0.2, 0.0, 0.0)
    seg = plan_cartesian(r, Move(Interpolation.CIRCULAR, end, via=via), JointState(q0))
    s = seg.sample_many(seg.times(RATE))
    p = tcp_positions(r, s.q)
    a, b, c = t0[:3, 3], via[:3, 3], end[:3, 3]
    centre = _circumcentre(a, b, c)
    radius = np.linalg.norm(a - centre)
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    assert np.abs(np.linalg.norm(p - centre, axis=1) - radius).max() < 1e-6
    assert np.abs((p - centre) @ n).max() < 1e-6
    assert np.linalg.norm(p - b, axis=1).min() < 0.5 * 0.5 / RATE + 1e-6  # passes the via
    assert p[-1] == pytest.approx(c, abs=1e-9)
    assert_joint_limits(r, s)


def test_degenerate_arcs_are_rejected_with_the_points():
    r = robot("puma560")
    q0 = ready(r)
    t0 = r.fk(q0)
    mid, end = t0.copy(), t0.copy()
    mid[:3, 3] += (0.05, 0.0, 0.0)
    end[:3, 3] += (0.1, 0.0, 0.0)
    with pytest.raises(DegenerateArcError, match="colinear"):
        plan_cartesian(r, Move(Interpolation.CIRCULAR, end, via=mid), JointState(q0))
    with pytest.raises(DegenerateArcError, match="coincide"):
        plan_cartesian(r, Move(Interpolation.CIRCULAR, end, via=t0), JointState(q0))


def test_too_fast_linear_is_slowed_and_meets_every_joint_limit():
    r = robot("puma560")
    q0 = ready(r)
    _, t1 = target(r, q0, (-0.15, 0.1, 0.05), (0.6, -0.4, 0.5))
    move = Move(Interpolation.LINEAR, t1, lin_spd=3.0, rot_spd=20.0, lin_acc=30.0,
                rot_acc=300.0)
    seg = plan_cartesian(r, move, JointState(q0))
    assert seg.slowdown > 1.0
    s = seg.sample_many(seg.times(RATE))
    assert_joint_limits(r, s)
    # slowed just enough: some joint uses most of its velocity or acceleration range
    use = max((np.abs(s.qd) / r.qd_max).max(), (np.abs(s.qdd) / r.qdd_max).max())
    assert use > 0.5


def test_pure_rotation_keeps_the_point_and_respects_rot_spd():
    r = robot("puma560")
    q0 = ready(r)
    t0, t1 = target(r, q0, (0.0, 0.0, 0.0), (0.0, 0.3, 0.2))
    seg = plan_cartesian(r, Move(Interpolation.LINEAR, t1, rot_spd=0.5), JointState(q0))
    s = seg.sample_many(seg.times(RATE))
    p = tcp_positions(r, s.q)
    assert np.abs(p - t0[:3, 3]).max() < 1e-6
    omega = (np.array([r.jacobian(q) for q in s.q]) @ s.qd[:, :, None])[:, 3:, 0]
    assert np.linalg.norm(omega, axis=1).max() <= 0.5 * TOL
    assert r.fk(s.q[-1])[:3, :3] == pytest.approx(t1[:3, :3], abs=1e-9)


def test_planning_errors_name_point_and_joint():
    r = robot("puma560")
    qa = ready(r)
    qb = qa.copy()
    qa[4], qb[4] = 0.2, -0.2  # the wrist flips through q5 = 0 half way
    with pytest.raises(SingularityError, match=r"s = .*mm.*joint\(s\) 4, 6"):
        plan_cartesian(r, Move(Interpolation.LINEAR, r.fk(qb)), JointState(qa))
    far = r.fk(qa)
    far[:3, 3] += (1.0, 0.0, 0.0)
    with pytest.raises(UnreachableError, match="mm"):
        plan_cartesian(r, Move(Interpolation.LINEAR, far), JointState(qa))
    r2 = robot("planar2r")
    q0 = np.array([2.8, -1.0])
    t1 = r2.fk(q0)
    t1[1, 3] -= 0.5  # joint 1 would pass +180°
    with pytest.raises(JointLimitError, match="joint 1"):
        plan_cartesian(r2, Move(Interpolation.LINEAR, t1), JointState(q0))
    with pytest.raises(PlannerError):
        plan_cartesian(r2, Move(Interpolation.LINEAR, t1), JointState(np.zeros(3)))


@pytest.mark.parametrize("name", ["puma560", "industrial6"])
def test_linear_starting_while_the_arm_moves(name):
    r = robot(name)
    q0 = ready(r)
    ptp = plan_ptp(r, q0, q0 + 0.6)
    mid = ptp.sample(0.5 * ptp.duration)  # the arm is moving at its top speed here
    assert np.abs(mid.qd).max() > 0.5 * r.qd_max.min()
    _, t1 = target(r, mid.q, (-0.1, 0.05, 0.05), (0.1, 0.0, 0.1))
    seg = plan_cartesian(r, Move(Interpolation.LINEAR, t1), JointState(mid.q, mid.qd, mid.qdd))
    first = seg.sample(0.0)
    assert first.q == pytest.approx(mid.q, abs=1e-12)
    assert first.qd == pytest.approx(mid.qd, abs=1e-9)  # velocity continuous at the start
    s = seg.sample_many(seg.times(RATE))
    assert np.all(np.abs(np.diff(s.qd, axis=0)).max(axis=0) <= r.qdd_max / RATE * TOL)
    assert np.all(np.abs(s.qd) <= r.qd_max * TOL)
    # once the transition is over the TCP is on the line and ends exactly at the target
    assert np.all(np.diff(s.t) > 0.0) and s.t[-1] == pytest.approx(seg.duration)
    late = s.t > seg.lead_in.duration
    p = tcp_positions(r, s.q[late])
    t0 = r.fk(mid.q)
    d = (t1[:3, 3] - t0[:3, 3]) / np.linalg.norm(t1[:3, 3] - t0[:3, 3])
    rel = p - t0[:3, 3]
    assert np.linalg.norm(rel - (rel @ d)[:, None] * d, axis=1).max() < 1e-6
    assert r.fk(s.q[-1]) == pytest.approx(t1, abs=1e-9)


@pytest.mark.parametrize("opt,lin_peak", [(SpeedOption.SPD_LIN, 0.06), (SpeedOption.SPD_ROT, 0.04),
                                          (SpeedOption.SPD_CONST, 0.04)])
def test_spd_opt_chooses_the_governing_speed(opt, lin_peak):
    # 0.1 m with 0.5 rad: $ROT_SPD = 0.2 rad/s allows 0.04 m/s, $LIN_SPD asks 0.06 m/s
    r = robot("puma560")
    q0 = ready(r)
    t0 = r.fk(q0)
    t1 = t0.copy()
    t1[:3, 3] += (0.0, 0.1, 0.0)
    t1[:3, :3] = Rotation.from_rotvec((0.0, 0.0, 0.5)).as_matrix() @ t0[:3, :3]
    move = Move(Interpolation.LINEAR, t1, lin_spd=0.06, rot_spd=0.2, spd_opt=opt, lin_acc=0.5,
                rot_acc=2.0)
    seg = plan_cartesian(r, move, JointState(q0))
    assert seg.slowdown == 1.0
    s = seg.sample_many(seg.times(RATE))
    twist = np.einsum("kij,kj->ki", np.array([r.jacobian(q) for q in s.q]), s.qd)
    assert np.linalg.norm(twist[:, :3], axis=1).max() == pytest.approx(lin_peak, rel=1e-6)
    assert np.linalg.norm(twist[:, 3:], axis=1).max() == pytest.approx(lin_peak * 5.0, rel=1e-6)
