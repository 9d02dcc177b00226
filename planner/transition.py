"""Joint-space transitions between two moving states, time-optimal within jerk limits (ruckig).

Used where a new motion must take over from the arm's current motion: the transition runs from
the current (q, q̇, q̈) to a state of the new trajectory, all joints synchronized, every joint
within its velocity, acceleration and jerk limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory
from vrc.planner.errors import InfeasibleError
from vrc.planner.laws import MotionLaw, PiecewiseProfile, profile_from_ruckig
from vrc.planner.segment import JointState, Samples, Segment, SegmentKind

__all__ = ["JointTransition", "TransitionSegment", "plan_transition"]


@dataclass(frozen=True, eq=False)
class JointTransition:
    """One ruckig profile per joint (absolute joint positions), synchronized in ``duration``."""

    profiles: tuple[PiecewiseProfile, ...]
    duration: float

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) each (m, n) at times t (m,) s; the target state after ``duration``."""
        cols = [p.evaluate(t) for p in self.profiles]
        return tuple(np.stack([c[k] for c in cols], axis=1) for k in range(3))


def plan_transition(start: JointState, goal: JointState, v_max: np.ndarray, a_max: np.ndarray,
                    j_max: np.ndarray) -> JointTransition:
    """The time-optimal synchronized transition from ``start`` to ``goal`` (n,) states under
    per-joint bounds v_max [rad/s], a_max [rad/s²], j_max [rad/s³] (n,).

    Raises:
        InfeasibleError: ruckig finds no trajectory (e.g. the goal state violates the limits).
    """
    n = start.q.size
    otg = Ruckig(n)
    inp = InputParameter(n)
    inp.current_position = start.q.tolist()
    inp.current_velocity = start.velocity().tolist()
    inp.current_acceleration = start.acceleration().tolist()
    inp.target_position = goal.q.tolist()
    inp.target_velocity = goal.velocity().tolist()
    inp.target_acceleration = goal.acceleration().tolist()
    inp.max_velocity = np.asarray(v_max, dtype=float).tolist()
    inp.max_acceleration = np.asarray(a_max, dtype=float).tolist()
    inp.max_jerk = np.asarray(j_max, dtype=float).tolist()
    traj = Trajectory(n)
    try:
        result = otg.calculate(inp, traj)
    except RuckigError as exc:  # invalid input, e.g. a target state beyond the limits
        raise InfeasibleError(f"no joint transition from the current motion: {exc}") from None
    if result not in (Result.Working, Result.Finished):
        raise InfeasibleError(f"no joint transition from the current motion ({result.name})")
    profiles = tuple(profile_from_ruckig(traj.profiles[0][j], MotionLaw.JERK_LIMITED, 0.0, 0.0)
                     for j in range(n))
    return JointTransition(profiles, float(traj.duration))


@dataclass(frozen=True, eq=False)
class TransitionSegment(Segment):
    """A joint move planned from a moving state: the ruckig transition to rest at the target."""

    transition: JointTransition
    kind: SegmentKind = SegmentKind.JOINT

    @property
    def duration(self) -> float:
        return self.transition.duration

    @property
    def dof(self) -> int:
        return len(self.transition.profiles)

    def sample_many(self, ts: np.ndarray) -> Samples:
        ts = np.asarray(ts, dtype=float)
        q, qd, qdd = self.transition.evaluate(ts)
        return Samples(ts, q, qd, qdd)
