"""Uniform dynamic time scaling (seed 001): stretch a trajectory in time by k so that every
joint torque stays within its peak.

With normalized time t' = k t the velocities scale by 1/k and the accelerations by 1/k², so the
rigid-body and rotor-inertia torque minus gravity scales by 1/k² while gravity does not:
τ_k = (τ − g)/k² + g. Friction does not follow that law: its viscous part scales by 1/k and its
Coulomb part not at all, so it is evaluated at the scaled velocities: τ_k = (τ − g − f)/k² + g +
f(q̇/k). The result is the smallest k for which max |τ_k,i| / τ_peak,i = 1 on the sample grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from vrc.planner.errors import InfeasibleError
from vrc.planner.segment import Samples, Segment, SegmentKind

__all__ = ["ScaledSegment", "torque_profile", "uniform_scaling"]


@dataclass(frozen=True, eq=False)
class ScaledSegment(Segment):
    """``base`` run k times slower (k < 1: faster): q(t) = q_base(t/k)."""

    base: Segment
    k: float
    kind: SegmentKind = SegmentKind.SCALED

    @property
    def duration(self) -> float:
        return self.base.duration * self.k

    @property
    def dof(self) -> int:
        return self.base.dof

    @property
    def has_pose(self) -> bool:
        return self.base.has_pose

    def sample_many(self, ts: np.ndarray) -> Samples:
        ts = np.asarray(ts, dtype=float)
        s = self.base.sample_many(ts / self.k)
        return Samples(ts, s.q, s.qd / self.k, s.qdd / self.k**2, s.pose)


def torque_profile(robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Joint torques (m, n) N·m of samples q, qd, qdd (m, n) by the robot's full inverse
    dynamics (rotor inertia and friction included)."""
    return np.array([robot.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])


def uniform_scaling(robot, segment: Segment, rate_hz: float = 1000.0
                    ) -> tuple[float, ScaledSegment]:
    """The smallest time-scaling factor k keeping |τ| ≤ tau_peak on a ``rate_hz`` grid.

    Args:
        robot: a :class:`planner.robot.RobotLike` (inverse_dynamics, gravity, friction,
            tau_peak).
        segment: any planned segment.
        rate_hz: density of the checked grid (in the segment's own time).

    Returns:
        (k, the scaled segment); k > 1 slows down a too-fast trajectory, k < 1 speeds up one
        with torque to spare.

    Raises:
        InfeasibleError: gravity (plus Coulomb friction) alone exceeds a joint's peak torque.
    """
    s = segment.sample_many(segment.times(rate_hz))
    g = np.array([robot.gravity(x) for x in s.q])
    f = robot.friction(s.qd)
    inertial = torque_profile(robot, s.q, s.qd, s.qdd) - g - f
    peak = np.asarray(robot.tau_peak, dtype=float)

    def ratio(k: float) -> float:
        tau = inertial / (k * k) + g + robot.friction(s.qd / k)
        return float(np.max(np.abs(tau) / peak))

    static = np.abs(g + robot.friction(s.qd * 1e-12)) / peak
    if static.max() >= 1.0:
        m, j = np.unravel_index(int(np.argmax(static)), static.shape)
        raise InfeasibleError(f"gravity alone needs {static[m, j] * 100:.1f} % of joint {j + 1}'s "
                              f"peak torque at t = {s.t[m]:.3f} s: no time scaling helps")
    lo, hi = 1.0, 1.0
    if ratio(1.0) > 1.0:
        while ratio(hi) > 1.0:
            lo, hi = hi, hi * 2.0
            if hi > 1e6:
                raise InfeasibleError("no time scaling brings the torques within the peak")
    else:
        while ratio(lo) <= 1.0 and lo > 1e-6:
            hi, lo = lo, lo / 2.0
    for _ in range(60):  # bisection: max ratio is decreasing in k on this bracket
        mid = math.sqrt(lo * hi)
        if ratio(mid) > 1.0:
            lo = mid
        else:
            hi = mid
    return hi, ScaledSegment(segment, hi)
