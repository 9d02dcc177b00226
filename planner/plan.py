"""Entry points: one :class:`Move` → one Segment; a queue of moves → one blended Trajectory."""

from __future__ import annotations

import numpy as np
from vrc.planner.blend import Trajectory, join
from vrc.planner.cartesian import plan_cartesian
from vrc.planner.errors import InvalidMoveError, UnreachableError
from vrc.planner.joint import check_joint_limits, joint_limits_for, plan_ptp
from vrc.planner.laws import MotionLaw
from vrc.planner.request import Interpolation, Move
from vrc.planner.segment import JointState, Segment
from vrc.planner.transition import TransitionSegment, plan_transition

__all__ = ["joint_target", "plan_move", "plan_moves"]


def _mm(pose: np.ndarray) -> str:
    return "(" + ", ".join(f"{1000.0 * x:.1f}" for x in pose[:3, 3]) + ") mm"


def joint_target(robot, move: Move, seed: np.ndarray) -> np.ndarray:
    """The target joints (n,) of a move: the given joint vector, or the inverse kinematics of
    the pose in configuration ``move.cnfg`` (default: the seed's), nearest to ``seed``."""
    target = move.target
    if target.shape == (robot.dof,):
        return target
    if target.shape != (4, 4):
        raise InvalidMoveError(f"move target must be ({robot.dof},) joints or a (4, 4) pose, "
                               f"got shape {target.shape}")
    cnfg = move.cnfg if move.cnfg is not None else robot.config_of(seed)
    try:
        q = np.asarray(robot.ik(target, cnfg, seed), dtype=float)
    except Exception as exc:  # the model's own exception type: wrap it, keep its reason
        raise UnreachableError(f"target {_mm(target)} (configuration {cnfg!r}) is unreachable:"
                               f" {exc}") from None
    check_joint_limits(robot, q, f"target {_mm(target)}")
    return q


def plan_move(robot, move: Move, start: JointState, rate_hz: float = 100.0) -> Segment:
    """Plan one move from the joint state ``start`` (at rest or moving).

    JOINT moves: a synchronized straight line in joint space from rest; from a moving state, the
    time-optimal jerk-limited transition to rest at the target (ruckig). LINEAR / CIRCULAR: see
    :func:`planner.cartesian.plan_cartesian`.

    Raises:
        PlannerError subclasses naming the point and the joint.
    """
    q0 = np.asarray(start.q, dtype=float)
    if q0.shape != (robot.dof,) or not np.all(np.isfinite(q0)):
        raise InvalidMoveError(f"start joints must be finite with shape ({robot.dof},)")
    if move.interpolation is not Interpolation.JOINT:
        return plan_cartesian(robot, move, start, rate_hz)
    q1 = joint_target(robot, move, q0)
    moving = np.any(start.velocity() != 0.0) or np.any(start.acceleration() != 0.0)
    if not moving:
        return plan_ptp(robot, q0, q1, move.law, move.override)
    v, a, d, _ = joint_limits_for(robot, MotionLaw.TRAPEZOIDAL, move.override)
    j = robot.qddd_max * move.override.speed**3
    goal = JointState(q1)
    return TransitionSegment(plan_transition(start, goal, v, np.minimum(a, d), j))


def plan_moves(robot, moves: list[Move], start: JointState, rate_hz: float = 100.0
               ) -> Trajectory:
    """Plan a queue of moves, each from the previous target, and join them: a move whose
    ``fly`` is set blends into the next one (the last move always stops)."""
    if not moves:
        raise InvalidMoveError("no moves to plan")
    segs: list[Segment] = []
    state = start
    for move in moves:
        seg = plan_move(robot, move, state, rate_hz)
        segs.append(seg)
        end = seg.sample(seg.duration)
        state = JointState(end.q)
    return join(robot, segs, [m.fly for m in moves[:-1]])
