"""The reference trajectory: peaks at the requested fraction of the limits (measured on a dense
grid, not read back from the formulas), derivatives consistent by finite differences, rest at
both ends, inside the joint range."""

from __future__ import annotations

import numpy as np
import pytest
from vrc.controller.servo import ServoError, exercise_trajectory

Q_MIN = np.array([-2.8, -1.9, -0.9, -4.6, -1.7, -4.6])
Q_MAX = np.array([2.8, 1.9, 3.9, 4.6, 1.7, 4.6])
QD_MAX = np.array([2.0, 2.0, 2.5, 5.0, 5.0, 6.0])
QDD_MAX = np.array([6.0, 5.0, 8.0, 20.0, 20.0, 30.0])


def _dense(traj, dt=1e-4):
    t = np.arange(0.0, traj.duration + 0.05, dt)
    q, qd, qdd = traj.sample_many(t)
    one = traj.sample(t[1234])  # the scalar path agrees with the vectorized one
    np.testing.assert_array_equal(one.q, q[1234])
    np.testing.assert_array_equal(one.qdd, qdd[1234])
    return t, q, qd, qdd


def test_every_axis_reaches_seventy_percent_of_its_limits():
    traj = exercise_trajectory(Q_MIN, Q_MAX, QD_MAX, QDD_MAX, fraction=0.7)
    _, q, qd, qdd = _dense(traj)
    np.testing.assert_allclose(np.max(np.abs(qd), axis=0), 0.7 * QD_MAX, rtol=1e-3)
    np.testing.assert_allclose(np.max(np.abs(qdd), axis=0), 0.7 * QDD_MAX, rtol=1e-3)
    assert np.all(q >= Q_MIN) and np.all(q <= Q_MAX)


def test_derivatives_agree_with_finite_differences_and_motion_is_rest_to_rest():
    traj = exercise_trajectory(Q_MIN, Q_MAX, QD_MAX, QDD_MAX)
    dt = 1e-4
    _, q, qd, qdd = _dense(traj, dt)
    np.testing.assert_allclose(np.gradient(q, dt, axis=0), qd, atol=2e-3)
    np.testing.assert_allclose(np.gradient(qd, dt, axis=0), qdd, atol=3e-2)
    np.testing.assert_allclose(q[0], q[-1], atol=1e-12)  # back where it started
    assert not qd[0].any() and not qd[-1].any() and not qdd[-1].any()
    assert np.all(np.ptp(q, axis=0) > 0.1)  # every axis moves


def test_a_short_joint_range_shortens_the_stroke_and_keeps_the_acceleration_peak():
    q_min, q_max = Q_MIN.copy(), Q_MAX.copy()
    q_min[0], q_max[0] = -0.1, 0.1  # 0.2 rad of range: far less than the natural stroke
    traj = exercise_trajectory(q_min, q_max, QD_MAX, QDD_MAX, range_fraction=0.8)
    _, q, qd, qdd = _dense(traj)
    assert np.ptp(q[:, 0]) == pytest.approx(0.16, rel=1e-6)
    assert np.max(np.abs(qdd[:, 0])) == pytest.approx(0.7 * QDD_MAX[0], rel=1e-3)
    assert np.max(np.abs(qd[:, 0])) < 0.7 * QD_MAX[0]  # never above a limit
    assert traj.peak_acceleration[0] == pytest.approx(0.7 * QDD_MAX[0])


def test_invalid_limits_are_rejected():
    with pytest.raises(ServoError):
        exercise_trajectory(Q_MAX, Q_MIN, QD_MAX, QDD_MAX)
