"""Joint PTP: limits on 1 kHz sampling for 500 random moves per robot, synchronization, line."""

from __future__ import annotations

import numpy as np
import pytest
from vrc.planner.errors import InvalidMoveError, JointLimitError
from vrc.planner.joint import joint_limits_for, plan_ptp
from vrc.planner.laws import MotionLaw
from vrc.planner.request import Override

TOL = 1 + 1e-6
RATE = 1000.0


def test_500_random_moves_keep_limits_and_finish_together(any_robot):
    robot = any_robot
    rng = np.random.default_rng(4)
    laws = list(MotionLaw)
    worst = np.zeros(3)
    for k in range(500):
        q0 = rng.uniform(robot.q_min, robot.q_max)
        q1 = rng.uniform(robot.q_min, robot.q_max)
        law = laws[k % len(laws)]
        ovr = Override(speed=float(rng.uniform(0.2, 1.0)), acc=float(rng.uniform(0.5, 1.0)))
        seg = plan_ptp(robot, q0, q1, law, ovr)
        v, a, d, j = joint_limits_for(robot, law, ovr)
        t = seg.times(RATE)
        s = seg.sample_many(t)
        ratio_v = np.abs(s.qd).max(axis=0) / v
        ratio_a = np.abs(s.qdd).max(axis=0) / np.maximum(a, d)
        worst[0] = max(worst[0], ratio_v.max())
        worst[1] = max(worst[1], ratio_a.max())
        # finite differences: velocity changes between samples as the acceleration allows
        dv = np.abs(np.diff(s.qd, axis=0)).max(axis=0)
        assert np.all(dv <= np.maximum(a, d) / RATE * TOL)
        if law is MotionLaw.JERK_LIMITED:
            jerk = np.abs(np.diff(s.qdd, axis=0)).max(axis=0) * RATE
            worst[2] = max(worst[2], (jerk / j).max())
        # ends exactly at the target, at rest; straight line in joint space
        assert s.q[-1] == pytest.approx(q1, abs=1e-12) and np.all(s.qd[-1] == 0.0)
        delta = q1 - q0
        frac = (s.q - q0) @ delta / (delta @ delta)
        assert np.abs(s.q - q0 - frac[:, None] * delta).max() < 1e-9
        # synchronized: every moving joint is still moving one sample before the end
        late = seg.sample(seg.duration - 1.0 / RATE)
        moving = np.abs(delta) > 1e-6
        assert np.all(np.abs(late.qd[moving]) > 0.0)
    assert worst[0] <= TOL and worst[1] <= TOL and worst[2] <= TOL, worst
    # at full override some move uses (nearly) the whole velocity or acceleration range
    assert max(worst[0], worst[1]) > 0.9


def test_binding_joint_duration_is_the_trapezoid_formula(any_robot):
    robot = any_robot
    q0 = 0.5 * (robot.q_min + robot.q_max)
    q1 = q0.copy()
    q1[0] += 1.0  # joint 1 alone moves 1 rad
    seg = plan_ptp(robot, q0, q1)
    v, a = robot.qd_max[0], robot.qdd_max[0]
    expected = 1.0 / v + v / a if v * v / a < 1.0 else 2.0 * np.sqrt(1.0 / a)
    assert seg.duration == pytest.approx(expected, rel=1e-12)


def test_override_slows_the_move(any_robot):
    robot = any_robot
    q0 = 0.5 * (robot.q_min + robot.q_max)
    q1 = q0 + 0.3 * (robot.q_max - q0)
    full = plan_ptp(robot, q0, q1).duration
    half = plan_ptp(robot, q0, q1, override=Override(speed=0.5)).duration
    # v·0.5 and a·0.25: every phase takes exactly twice as long (uniform time scaling)
    assert half == pytest.approx(2.0 * full, rel=1e-12)


def test_target_outside_the_joint_range_names_the_joint(any_robot):
    robot = any_robot
    q0 = 0.5 * (robot.q_min + robot.q_max)
    q1 = q0.copy()
    q1[1] = robot.q_max[1] + 0.1
    with pytest.raises(JointLimitError, match="joint 2"):
        plan_ptp(robot, q0, q1)
    with pytest.raises(InvalidMoveError):
        plan_ptp(robot, q0, q1[:1])
