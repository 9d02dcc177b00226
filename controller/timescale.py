"""Path-time scaling: HOLD, START and the pendant override without leaving the path.

The motion queue samples planned segments at a *path time* τ that advances at a rate r ∈ [0, 1]
of the real (virtual-clock) time: dτ/dt = r. The reference is then

    q_d = q(τ),   q̇_d = r · q'(τ),   q̈_d = r² · q''(τ) + ṙ · q'(τ)

so changing r keeps the arm exactly on its path and only changes its speed. r follows its target
(the override fraction, or 0 while held) with a bounded rate of change |ṙ| ≤ ``max_rate_change``
(1/s) and a smooth (quadratic) start and end of each change, so the added acceleration ṙ·q'
stays bounded: HOLD decelerates on the path, START resumes it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PathClock", "PathTime"]


@dataclass(frozen=True)
class PathTime:
    """One step of the path clock: path time τ (s), rate r and its derivative ṙ (1/s)."""

    tau: float
    rate: float
    rate_dot: float


class PathClock:
    """Integrates dτ/dt = r with r slewing towards a target.

    Args:
        rate: initial rate r (1 = planned speed).
        max_rate_change: bound on |ṙ| in 1/s; 2.0 brings a full-speed move to rest in 0.5 s.
    """

    def __init__(self, rate: float = 1.0, max_rate_change: float = 2.0):
        self.tau = 0.0
        self.rate = rate
        self.rate_dot = 0.0
        self.target = rate
        self.max_rate_change = max_rate_change
        self.held = False
        self.override = rate

    def set_override(self, fraction: float) -> None:
        """New speed override in (0, 1] (the pendant's $ARM_OVR / 100)."""
        self.override = min(max(fraction, 1e-3), 1.0)
        self._retarget()

    def hold(self) -> None:
        """Decelerate to a stop on the path."""
        self.held = True
        self._retarget()

    def start(self) -> None:
        """Resume after a HOLD."""
        self.held = False
        self._retarget()

    def _retarget(self) -> None:
        self.target = 0.0 if self.held else self.override

    @property
    def stopped(self) -> bool:
        """True when held and at rest."""
        return self.held and self.rate == 0.0

    def advance(self, dt: float) -> PathTime:
        """Advance by dt seconds of real time and return the new (τ, r, ṙ)."""
        error = self.target - self.rate
        # A slew limited in rate of change, with the slope shrinking near the target so that r
        # arrives without a kink: ṙ = sign(e)·min(ṙmax, sqrt(2·ṙmax·|e|/T)) for T = 0.1 s.
        limit = self.max_rate_change
        if abs(error) < 1e-12:
            self.rate, rate_dot = self.target, 0.0
        else:
            soft = (2.0 * limit * abs(error) / 0.1) ** 0.5
            rate_dot = min(limit, soft, abs(error) / dt) * (1.0 if error > 0 else -1.0)
            self.rate = min(max(self.rate + rate_dot * dt, 0.0), 1.0)
        old_rate = self.rate - rate_dot * dt
        self.tau += 0.5 * (old_rate + self.rate) * dt  # trapezoid: exact for piecewise-linear r
        self.rate_dot = rate_dot
        return PathTime(self.tau, self.rate, rate_dot)

    def advance_many(self, dt: float, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by ``count`` steps of dt seconds; return (τ, r, ṙ) after each step, arrays
        (count,): the floats :meth:`advance` gives step by step (once the rate is at its
        target and no longer slews, each step adds the same 0.5·(r + r)·dt, summed in order
        by one accumulate)."""
        taus, rates, dots = [], [], []
        while len(taus) < count:
            pt = self.advance(dt)
            taus.append(pt.tau)
            rates.append(pt.rate)
            dots.append(pt.rate_dot)
            rest = count - len(taus)
            if rest and pt.rate_dot == 0.0 and self.rate == self.target:
                steady = np.full(rest + 1, 0.5 * (self.rate + self.rate) * dt)  # the trapezoid
                steady[0] = self.tau
                steady = np.add.accumulate(steady)  # (in order: the sums step by step make)
                self.tau = float(steady[-1])
                return (np.concatenate([taus, steady[1:]]),
                        np.concatenate([rates, np.full(rest, self.rate)]),
                        np.concatenate([dots, np.zeros(rest)]))
        return np.array(taus), np.array(rates), np.array(dots)

    def reset(self, tau: float = 0.0) -> None:
        """Restart the path time (a new segment starts) keeping the current rate."""
        self.tau = tau
