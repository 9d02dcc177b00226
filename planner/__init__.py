"""Motion planning: paths, motion laws, fly-by blending, dynamic scaling and immutable Segments.

Imports nothing else of the project: the robot is injected through the Protocol of
:mod:`planner.robot` (``controller.model.Robot`` satisfies it).

Public API (SI units; arrays (n,) per joint):
  * requests: :class:`Move` (+ :class:`Interpolation`, :class:`MotionLaw`, :class:`Fly`,
    :class:`FlyType`, :class:`Override`, :class:`OrientationType`, :class:`SpeedOption`),
    :class:`JointState` (start state, may be moving);
  * planning: :func:`plan_move` (one move → Segment), :func:`plan_moves` (queue → blended
    :class:`Trajectory`), :func:`join` (blend planned segments), :func:`plan_ptp`,
    :func:`plan_cartesian`, :func:`make_profile` (scalar laws);
  * segments: :class:`Segment` with ``duration``, ``sample(t)`` → :class:`Sample`,
    ``sample_many(ts)`` → :class:`Samples`;
  * dynamics: :func:`uniform_scaling` (seed 001's k), :func:`time_optimal` (TOPP-RA method)
    on a :class:`SplinePath` or any path with ``s_end`` and ``derivatives(s)``;
  * errors: :class:`PlannerError` and subclasses.
"""

from vrc.planner.blend import BlendInfo, BlendKind, Trajectory, join
from vrc.planner.cartesian import CartesianSegment, plan_cartesian
from vrc.planner.errors import (
    DegenerateArcError,
    InfeasibleError,
    InvalidMoveError,
    JointLimitError,
    PlannerError,
    SingularityError,
    UnreachableError,
)
from vrc.planner.joint import JointSegment, plan_ptp
from vrc.planner.laws import LawLimits, MotionLaw, Profile, make_profile
from vrc.planner.plan import joint_target, plan_move, plan_moves
from vrc.planner.request import (
    Fly,
    FlyType,
    Interpolation,
    Move,
    OrientationType,
    Override,
    SpeedOption,
)
from vrc.planner.robot import RobotLike
from vrc.planner.scaling import ScaledSegment, uniform_scaling
from vrc.planner.segment import JointState, Sample, Samples, Segment, SegmentKind
from vrc.planner.topp import SplinePath, TimeOptimalSegment, time_optimal

__all__ = [
    "BlendInfo",
    "BlendKind",
    "CartesianSegment",
    "DegenerateArcError",
    "Fly",
    "FlyType",
    "InfeasibleError",
    "Interpolation",
    "InvalidMoveError",
    "JointLimitError",
    "JointSegment",
    "JointState",
    "LawLimits",
    "MotionLaw",
    "Move",
    "OrientationType",
    "Override",
    "PlannerError",
    "Profile",
    "RobotLike",
    "Sample",
    "Samples",
    "ScaledSegment",
    "Segment",
    "SegmentKind",
    "SingularityError",
    "SpeedOption",
    "SplinePath",
    "TimeOptimalSegment",
    "Trajectory",
    "UnreachableError",
    "join",
    "joint_target",
    "make_profile",
    "plan_cartesian",
    "plan_move",
    "plan_moves",
    "plan_ptp",
    "time_optimal",
    "uniform_scaling",
]
