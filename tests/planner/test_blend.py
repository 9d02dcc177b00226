"""Fly-by blends: continuity on 1 kHz samples, FLY_CART distance via FK, no dip when collinear,
joint/Cartesian/mixed junctions, the stop fallback."""

from __future__ import annotations

import numpy as np
import pytest
from vrc.planner.blend import BlendKind, join
from vrc.planner.cartesian import plan_cartesian
from vrc.planner.errors import InvalidMoveError
from vrc.planner.joint import plan_ptp
from vrc.planner.laws import MotionLaw
from vrc.planner.request import Fly, FlyType, Interpolation, Move
from vrc.planner.segment import JointState

from tests.planner.conftest import ready, robot

RATE = 1000.0
TOL = 1 + 1e-6


def end_q(seg):
    return seg.sample(seg.duration).q


def lin(r, q_start, pose, **kw):
    return plan_cartesian(r, Move(Interpolation.LINEAR, pose, **kw), JointState(q_start))


def assert_continuous(r, tr):
    t = tr.times(RATE)
    s = tr.sample_many(t)
    assert np.all(np.diff(s.t) > 0.0)
    # velocity changes between consecutive samples no more than the acceleration limit allows
    assert np.all(np.abs(np.diff(s.qd, axis=0)).max(axis=0) <= r.qdd_max / RATE * TOL)
    assert np.all(np.abs(s.qd).max(axis=0) <= r.qd_max * TOL)
    # positions integrate the velocities (no jump anywhere, blends included)
    dq = np.diff(s.q, axis=0)
    mid = 0.5 * (s.qd[1:] + s.qd[:-1]) * np.diff(s.t)[:, None]
    assert np.abs(dq - mid).max() < 1e-4
    return s


@pytest.mark.parametrize("name", ["puma560", "planar2r", "industrial6"])
def test_random_joint_blends_are_continuous_and_within_limits(name):
    r = robot(name)
    rng = np.random.default_rng(7)
    laws = list(MotionLaw)
    flown = 0
    for k in range(8):
        qs = [0.5 * (r.q_min + r.q_max)]
        segs = []
        for _ in range(3):
            q1 = rng.uniform(0.6 * r.q_min, 0.6 * r.q_max)
            segs.append(plan_ptp(r, qs[-1], q1, laws[k % 4]))
            qs.append(q1)
        pct = float(rng.uniform(20, 100))
        tr = join(r, segs, [Fly(percent=pct), Fly(percent=pct)])
        assert tr.duration <= sum(s.duration for s in segs)  # flying never costs time
        s = assert_continuous(r, tr)
        if laws[k % 4] is MotionLaw.JERK_LIMITED:  # jerk (finite differences) within limits
            jerk = np.abs(np.diff(s.qdd, axis=0)) * RATE
            assert np.all(jerk.max(axis=0) <= r.qddd_max * TOL)
        assert s.q[-1] == pytest.approx(qs[-1], abs=1e-9)
        assert s.qd[-1] == pytest.approx(0.0, abs=1e-12)
        flown += sum(b.kind is BlendKind.JOINT for b in tr.blends)
    assert flown >= 8  # most junctions really fly


def collinear_pair(r, law):
    q0 = ready(r)
    t0 = r.fk(q0)
    step = np.array([-0.2, 0.1, 0.1]) if r.dof >= 6 else np.array([-0.15, 0.1, 0.0])
    t1, t2 = t0.copy(), t0.copy()
    t1[:3, 3] += step
    t2[:3, 3] += 2 * step
    a = lin(r, q0, t1, lin_spd=0.15, law=law, lin_acc=1.0, lin_jerk=10.0)
    b = lin(r, end_q(a), t2, lin_spd=0.15, law=law, lin_acc=1.0, lin_jerk=10.0)
    return a, b


@pytest.mark.parametrize("name", ["industrial6", "planar2r"])
@pytest.mark.parametrize("law", [MotionLaw.TRAPEZOIDAL, MotionLaw.JERK_LIMITED])
def test_collinear_linear_blend_has_no_speed_dip(name, law):
    r = robot(name)
    a, b = collinear_pair(r, law)
    assert a.slowdown == 1.0 and b.slowdown == 1.0  # both really run at $LIN_SPD
    tr = join(r, [a, b], [Fly()])
    assert tr.blends[0].kind is BlendKind.CARTESIAN
    s = assert_continuous(r, tr)
    # TCP speed from the robot's own Jacobian: constant through the whole blend window
    info = tr.blends[0]
    w = (s.t >= info.start - 0.05) & (s.t <= info.start + info.overlap + 0.05)
    jac = np.array([r.jacobian(q) for q in s.q[w]])
    speed = np.linalg.norm((jac @ s.qd[w][:, :, None])[:, :3, 0], axis=1)
    assert speed == pytest.approx(0.15, rel=1e-6)


@pytest.mark.parametrize("dist", [0.005, 0.02, 0.05])
def test_fly_cart_stays_within_fly_dist_of_the_corner(dist):
    r = robot("puma560")
    q0 = ready(r)
    t0 = r.fk(q0)
    t1, t2 = t0.copy(), t0.copy()
    t1[:3, 3] += (-0.12, 0.06, 0.0)
    t2[:3, 3] = t1[:3, 3] + (0.0, 0.0, 0.12)  # a right-angle corner at t1
    a = lin(r, q0, t1, lin_spd=0.3)
    b = lin(r, end_q(a), t2, lin_spd=0.3)
    tr = join(r, [a, b], [Fly(FlyType.FLY_CART, distance=dist)])
    assert tr.blends[0].kind is BlendKind.CARTESIAN
    s = assert_continuous(r, tr)
    info = tr.blends[0]
    w = (s.t >= info.start) & (s.t <= info.start + info.overlap)
    tcp = np.array([r.fk(q)[:3, 3] for q in s.q])
    # inside the blend the TCP never leaves the FLY_DIST ball around the corner...
    assert np.linalg.norm(tcp[w] - t1[:3, 3], axis=1).max() <= dist * TOL
    # ...and outside it, it is on one of the two lines (the blend cuts the corner)
    assert np.linalg.norm(tcp - t1[:3, 3], axis=1).min() > 1e-4
    assert tr.duration < a.duration + b.duration


def test_mixed_joint_and_cartesian_blend():
    r = robot("industrial6")
    q0 = ready(r)
    a = plan_ptp(r, q0, q0 + np.array([0.2, -0.1, 0.1, 0.2, -0.1, 0.3]))
    t1 = r.fk(end_q(a))
    t1[:3, 3] += (0.1, 0.1, -0.05)
    b = lin(r, end_q(a), t1)
    c = plan_ptp(r, end_q(b), q0)
    tr = join(r, [a, b, c], [Fly(), Fly(percent=50.0)])
    assert [x.kind for x in tr.blends] == [BlendKind.JOINT, BlendKind.JOINT]
    assert_continuous(r, tr)


def test_stop_without_fly_and_bad_chains():
    r = robot("planar2r")
    q0 = ready(r)
    a = plan_ptp(r, q0, q0 + 0.3)
    b = plan_ptp(r, end_q(a), q0)
    tr = join(r, [a, b], [None])
    assert tr.duration == pytest.approx(a.duration + b.duration)
    assert tr.blends[0].kind is BlendKind.STOP
    assert np.all(tr.sample(a.duration).qd == 0.0)
    with pytest.raises(InvalidMoveError, match="does not start"):
        join(r, [a, a], [Fly()])
    with pytest.raises(InvalidMoveError):
        join(r, [a, b], [])


def test_fly_cart_between_joint_moves_is_checked_through_fk():
    r = robot("industrial6")
    q0 = ready(r)
    # every joint keeps its direction: the superposed accelerations partly cancel
    a = plan_ptp(r, q0, q0 + np.array([0.4, -0.2, 0.2, 0.1, 0.3, 0.1]))
    b = plan_ptp(r, end_q(a), q0 + np.array([0.6, -0.5, 0.3, 0.5, 0.4, 0.2]))
    corner = r.fk(end_q(a))[:3, 3]
    for dist in (0.02, 0.1):
        tr = join(r, [a, b], [Fly(FlyType.FLY_CART, distance=dist)])
        info = tr.blends[0]
        assert info.kind is BlendKind.JOINT
        s = assert_continuous(r, tr)
        w = (s.t >= info.start) & (s.t <= info.start + info.overlap)
        tcp = np.array([r.fk(q)[:3, 3] for q in s.q[w]])
        assert np.linalg.norm(tcp - corner, axis=1).max() <= dist * TOL
