"""Path-time scaling: the reference stays on the path; HOLD stops with bounded ṙ; START resumes."""

from __future__ import annotations

import numpy as np
from vrc.controller.timescale import PathClock


def test_hold_decelerates_smoothly_to_rest_and_start_resumes():
    clock = PathClock(1.0, max_rate_change=2.0)
    dt = 0.001
    for _ in range(100):
        clock.advance(dt)
    clock.hold()
    rates, taus = [], []
    for _ in range(2000):
        pt = clock.advance(dt)
        rates.append(pt.rate)
        taus.append(pt.tau)
        assert abs(pt.rate_dot) <= 2.0 + 1e-12
    assert clock.stopped
    assert np.all(np.diff(rates) <= 1e-15)  # monotone deceleration
    assert np.all(np.diff(taus) >= 0.0)  # path time never goes back
    # stopping from r = 1 at |ṙ| ≤ 2 takes at least 0.5 s
    first_zero = next(k for k, r in enumerate(rates) if r == 0.0)
    assert first_zero * dt >= 0.5
    clock.start()
    for _ in range(2000):
        pt = clock.advance(dt)
    assert pt.rate == 1.0


def test_override_scales_path_time_rate():
    clock = PathClock(1.0)
    clock.set_override(0.5)
    for _ in range(3000):
        pt = clock.advance(0.001)
    assert pt.rate == 0.5
    tau0 = clock.tau
    for _ in range(1000):
        clock.advance(0.001)
    assert abs((clock.tau - tau0) - 0.5) < 1e-9


def test_tau_integrates_rate_exactly_for_linear_ramps():
    clock = PathClock(0.0, max_rate_change=1.0)
    clock.target = 1.0
    total = 0.0
    prev = 0.0
    for _ in range(3000):
        pt = clock.advance(0.001)
        total += 0.5 * (prev + pt.rate) * 0.001
        prev = pt.rate
    assert abs(clock.tau - total) < 1e-12
