"""Joint PTP: a straight line in joint space, all joints synchronized to finish together.

q(t) = q0 + (q1 − q0)·σ(t), σ from 0 to 1 by a motion law whose bounds are the tightest joint's
limit divided by its travel, so every joint stays within its own velocity, acceleration (and jerk)
limit and all arrive at the same instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from vrc.planner.errors import InvalidMoveError, JointLimitError
from vrc.planner.laws import LawLimits, MotionLaw, Profile, make_profile
from vrc.planner.request import Override
from vrc.planner.segment import Samples, Segment, SegmentKind

__all__ = ["JointSegment", "LinearJointPath", "check_joint_limits", "joint_limits_for",
           "plan_ptp"]


@dataclass(frozen=True, eq=False)
class LinearJointPath:
    """q(s) = q0 + delta·s for s ∈ [0, 1]; q0, delta (n,) rad."""

    q0: np.ndarray
    delta: np.ndarray
    s_end: float = 1.0

    def derivatives(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') each (m, n) at s (m,)."""
        s = np.asarray(s, dtype=float)[:, None]
        ones = np.ones_like(s)
        return self.q0 + s * self.delta, ones * self.delta, np.zeros_like(ones * self.delta)


@dataclass(frozen=True, eq=False)
class JointSegment(Segment):
    """q0 + delta·σ(t) with σ = profile s / profile length (0 → 1). q0, delta: (n,) rad."""

    q0: np.ndarray
    delta: np.ndarray
    profile: Profile
    kind: SegmentKind = SegmentKind.JOINT

    @property
    def duration(self) -> float:
        return self.profile.duration

    @property
    def dof(self) -> int:
        return self.q0.size

    def sample_many(self, ts: np.ndarray) -> Samples:
        ts = np.asarray(ts, dtype=float)
        s, sd, sdd = self.profile.evaluate(ts)
        scale = 1.0 / self.profile.length if self.profile.length > 0 else 0.0
        d = self.delta * scale
        return Samples(ts, self.q0 + s[:, None] * d, sd[:, None] * d, sdd[:, None] * d)

    def as_path(self) -> LinearJointPath:
        """The straight joint line q(s) = q0 + delta·s, s ∈ [0, 1], for time-optimal scaling."""
        return LinearJointPath(self.q0, self.delta)

    def jerk_many(self, ts: np.ndarray) -> np.ndarray:
        """Joint jerk (m, n) rad/s³ at times ts (m,)."""
        scale = 1.0 / self.profile.length if self.profile.length > 0 else 0.0
        return self.profile.jerk(np.asarray(ts, dtype=float))[:, None] * (self.delta * scale)


def joint_limits_for(robot, law: MotionLaw, override: Override) -> tuple[np.ndarray, ...]:
    """Per-joint (v, a, d, j) bounds (n,) after the override: v·ovr, a·ovr²·acc, d·ovr²·dec,
    j·ovr³ (j = inf unless the law is jerk-limited)."""
    o = override.speed
    v = robot.qd_max * o
    a = robot.qdd_max * o * o * override.acc
    d = robot.qdd_max * o * o * override.dec
    if law is MotionLaw.JERK_LIMITED:
        j = robot.qddd_max * o**3 * min(override.acc, override.dec) ** 1.5
    else:
        j = np.full(robot.dof, math.inf)
    return v, a, d, j


def check_joint_limits(robot, q: np.ndarray, where: str) -> None:
    """Raise :class:`JointLimitError` naming the joint when q (n,) is outside its range."""
    low = q < robot.q_min - 1e-9
    high = q > robot.q_max + 1e-9
    bad = np.flatnonzero(low | high)
    if bad.size:
        i = int(bad[0])
        raise JointLimitError(
            f"{where}: joint {i + 1} at {math.degrees(q[i]):.3f}° is outside its range "
            f"[{math.degrees(robot.q_min[i]):.3f}°, {math.degrees(robot.q_max[i]):.3f}°]")


def plan_ptp(robot, q0: np.ndarray, q1: np.ndarray, law: MotionLaw = MotionLaw.TRAPEZOIDAL,
             override: Override | None = None, qd0: np.ndarray | None = None) -> JointSegment:
    """Plan a synchronized joint move from q0 to q1 (n,) rad.

    Args:
        robot: a :class:`planner.robot.RobotLike` (limits are read from it).
        q0, q1: start and target joints (n,) rad.
        law: motion law of σ.
        override: effective overrides (default 100 %).
        qd0: start velocity (n,) rad/s; only its component along q1 − q0 is used by the law
            (a non-parallel start velocity is handled by blending, see :mod:`planner.blend`).

    Raises:
        InvalidMoveError: shapes or values are wrong; JointLimitError: q1 out of range.
    """
    override = override or Override()
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    n = robot.dof
    if q0.shape != (n,) or q1.shape != (n,):
        raise InvalidMoveError(f"joint vectors must have shape ({n},), got {q0.shape} and "
                               f"{q1.shape}")
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(q1))):
        raise InvalidMoveError("joint vector contains NaN or infinity")
    check_joint_limits(robot, q1, "JOINT target")
    delta = q1 - q0
    v, a, d, j = joint_limits_for(robot, law, override)
    mag = np.abs(delta)
    moving = mag > 1e-15
    if not moving.any():
        return JointSegment(q0, delta, make_profile(law, 0.0, LawLimits(1.0, 1.0, 1.0, 1.0)))
    # σ in [0, 1]: the binding joint sets each bound
    lim = LawLimits(float(np.min(v[moving] / mag[moving])), float(np.min(a[moving] / mag[moving])),
                    float(np.min(d[moving] / mag[moving])),
                    float(np.min(j[moving] / mag[moving])) if law is MotionLaw.JERK_LIMITED
                    else math.inf)
    sigma_d0 = 0.0
    if qd0 is not None:
        qd0 = np.asarray(qd0, dtype=float)
        sigma_d0 = max(float(qd0 @ delta) / float(delta @ delta), 0.0)
    return JointSegment(q0, delta, make_profile(law, 1.0, lim, sigma_d0))
