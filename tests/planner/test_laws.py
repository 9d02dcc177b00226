"""Motion laws against closed-form durations and peaks, boundary conditions and limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from vrc.planner.errors import InvalidMoveError
from vrc.planner.laws import LawLimits, MotionLaw, make_profile

TOL = 1 + 1e-6


def dense(p, n=20001):
    t = np.linspace(0.0, p.duration, n)
    s, sd, sdd = p.evaluate(t)
    return t, s, sd, sdd


def test_trapezoid_duration_and_peaks_asymmetric():
    # L = 2, v = 1, a = 2, d = 4: Ta = 0.5 (0.25 m), Td = 0.25 (0.125 m), cruise 1.625 m
    p = make_profile(MotionLaw.TRAPEZOIDAL, 2.0, LawLimits(1.0, 2.0, 4.0))
    assert p.duration == pytest.approx(0.5 + 0.25 + 1.625, rel=1e-12)
    _t, s, sd, sdd = dense(p)
    assert sd.max() == pytest.approx(1.0, rel=1e-12)
    assert sdd.max() == pytest.approx(2.0) and sdd.min() == pytest.approx(-4.0)
    assert s[-1] == 2.0 and sd[-1] == 0.0
    assert p.accel_time == pytest.approx(0.5) and p.decel_time == pytest.approx(0.25)


def test_triangle_when_too_short():
    # rest to rest, L = 0.1, a = 2, d = 4: vp = sqrt(2 L a d / (a + d))
    p = make_profile(MotionLaw.TRAPEZOIDAL, 0.1, LawLimits(1.0, 2.0, 4.0))
    vp = math.sqrt(2 * 0.1 * 2 * 4 / 6)
    assert p.duration == pytest.approx(vp / 2 + vp / 4, rel=1e-12)
    _, s, sd, _ = dense(p)
    assert sd.max() == pytest.approx(vp, rel=1e-4)
    assert s[-1] == pytest.approx(0.1)


def test_trapezoid_from_moving_start():
    # v0 = 0.5: accel 0.25 s (0.1875 m), decel 0.5 s (0.25 m), cruise 1.5625 m
    p = make_profile(MotionLaw.TRAPEZOIDAL, 2.0, LawLimits(1.0, 2.0), v0=0.5)
    assert p.duration == pytest.approx(0.25 + 1.5625 + 0.5, rel=1e-12)
    _, s, sd, _ = dense(p)
    assert sd[0] == 0.5 and s[-1] == pytest.approx(2.0)


def test_trapezoid_overshoot_when_it_cannot_stop():
    # v0 = 3 m/s, d = 3: stops after 1.5 m beyond a 0.1 m target, then returns at rest
    p = make_profile(MotionLaw.TRAPEZOIDAL, 0.1, LawLimits(1.0, 3.0), v0=3.0)
    _t, s, sd, sdd = dense(p)
    assert s.max() == pytest.approx(1.5, rel=1e-6)
    assert s[-1] == pytest.approx(0.1) and sd[-1] == 0.0
    assert np.abs(sdd).max() <= 3.0 * TOL


@pytest.mark.parametrize("law,kv,ka", [(MotionLaw.CYCLOIDAL, 2.0, 2 * math.pi),
                                       (MotionLaw.QUINTIC, 15 / 8, 10 * math.sqrt(3) / 3)])
def test_analytic_rest_to_rest(law, kv, ka):
    L, v, a = 1.5, 1.0, 2.0
    p = make_profile(law, L, LawLimits(v, a))
    assert p.duration == pytest.approx(max(kv * L / v, math.sqrt(ka * L / a)), rel=1e-12)
    t, s, sd, sdd = dense(p)
    # boundary conditions: position, velocity and acceleration at both ends
    assert (s[0], sd[0], sdd[0]) == pytest.approx((0, 0, 0), abs=1e-12)
    assert (s[-1], sd[-1]) == pytest.approx((L, 0))
    _, _, sdd_end = p.evaluate(np.array([p.duration * (1 - 1e-9)]))
    assert abs(sdd_end[0]) < 1e-6
    assert sd.max() <= v * TOL and np.abs(sdd).max() <= a * TOL
    # velocity is the derivative of position (finite differences, independent of the formula)
    assert np.gradient(s, t)[1:-1] == pytest.approx(sd[1:-1], abs=1e-6)


@pytest.mark.parametrize("law", [MotionLaw.CYCLOIDAL, MotionLaw.QUINTIC,
                                 MotionLaw.TRAPEZOIDAL, MotionLaw.JERK_LIMITED])
@pytest.mark.parametrize("v0,L", [(0.5, 2.0), (0.5, 0.1), (2.0, 0.3), (0.3, 0.0)])
def test_every_law_from_a_moving_start(law, v0, L):
    lim = LawLimits(1.0, 2.0, 3.0, 20.0)
    p = make_profile(law, L, lim, v0=v0)
    t, s, sd, sdd = dense(p)
    assert s[0] == 0.0 and sd[0] == pytest.approx(v0)
    assert s[-1] == pytest.approx(L, abs=1e-9) and sd[-1] == 0.0
    assert np.abs(sd).max() <= max(lim.v, v0) * TOL
    if sd.min() >= 0.0:  # forward only: speeding up is s̈ > 0, slowing down s̈ < 0
        assert sdd.max() <= lim.a * TOL and -sdd.min() <= lim.dec * TOL
    else:  # overshoot and return: the bound depends on the direction
        assert np.abs(sdd).max() <= max(lim.a, lim.dec) * TOL
    # velocity changes between samples are what the acceleration allows (finite differences)
    assert np.abs(np.diff(sd)).max() <= max(lim.a, lim.dec) * (t[1] - t[0]) * TOL
    assert np.abs(np.diff(s) - 0.5 * (sd[1:] + sd[:-1]) * (t[1] - t[0])).max() < 1e-8


@pytest.mark.parametrize("L", [0.01, 0.3, 1.0, 5.0])
@pytest.mark.parametrize("v0", [0.0, 0.4])
def test_jerk_limited_within_limits_and_not_shorter_than_trapezoid(L, v0):
    lim = LawLimits(1.0, 2.0, 2.5, 15.0)
    p = make_profile(MotionLaw.JERK_LIMITED, L, lim, v0=v0)
    trap = make_profile(MotionLaw.TRAPEZOIDAL, L, lim, v0=v0)
    assert p.duration >= trap.duration - 1e-12
    t, s, sd, sdd = dense(p)
    assert sd.max() <= lim.v * TOL and sdd.max() <= lim.a * TOL and -sdd.min() <= lim.dec * TOL
    jerk = np.diff(sdd) / np.diff(t)  # finite-difference jerk, independent of the pieces
    assert np.abs(jerk).max() <= lim.j * TOL
    assert s[-1] == pytest.approx(L, abs=1e-9)


def test_bad_limits_are_planner_errors():
    with pytest.raises(InvalidMoveError):
        make_profile(MotionLaw.TRAPEZOIDAL, 1.0, LawLimits(0.0, 1.0))
    with pytest.raises(InvalidMoveError):
        make_profile(MotionLaw.TRAPEZOIDAL, float("nan"), LawLimits(1.0, 1.0))
    with pytest.raises(InvalidMoveError):
        make_profile(MotionLaw.JERK_LIMITED, 1.0, LawLimits(1.0, 1.0))  # no jerk bound
