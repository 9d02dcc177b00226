"""Cartesian segments: a LINEAR or CIRCULAR path, a motion law on its arc length, and the
kinematic inversion at the interpolation rate.

The law's speed comes from $LIN_SPD / $ROT_SPD per $SPD_OPT; when the joints cannot follow (a
wrist that would exceed its velocity, acceleration or jerk limit), the whole segment is slowed by
a uniform time scaling just enough that every joint meets its limits — never rejected for that.
A segment may start while the arm moves: the start velocity's component along the path feeds
the law; when the arm's motion is not along the path, a time-optimal jerk-limited joint
transition (ruckig, every joint within its limits) takes the arm from its current state onto the
path's state at the end of the law's speed-up, and the path is followed exactly from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from vrc.planner.errors import InvalidMoveError
from vrc.planner.hermite import HermitePath
from vrc.planner.inversion import SINGULAR_TOL, invert_path, task_rows
from vrc.planner.joint import check_joint_limits, joint_limits_for
from vrc.planner.laws import LawLimits, MotionLaw, Profile, make_profile
from vrc.planner.paths import ArcPath, CartesianPath, LinePath
from vrc.planner.request import Interpolation, Move, SpeedOption
from vrc.planner.segment import JointState, Samples, Segment, SegmentKind
from vrc.planner.transition import JointTransition, plan_transition

__all__ = ["CartesianJointPath", "CartesianSegment", "cartesian_limits", "plan_cartesian"]

#: joint limits are targeted at this fraction, covering interpolation between knots
LIMIT_MARGIN = 0.999
_REFINE = 4  # evaluation points per knot interval when measuring joint usage


@dataclass(frozen=True, eq=False)
class CartesianJointPath:
    """q(s) (Hermite through the inversion knots) and the tool pose of a Cartesian path,
    s in the path's units (m of arc length, rad for pure rotations)."""

    path: CartesianPath
    joints: HermitePath

    @property
    def s_end(self) -> float:
        return float(self.path.length)

    def derivatives(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') each (m, n) at s (m,)."""
        q, dq, ddq = self.joints.evaluate(np.asarray(s, dtype=float), 2)
        return q, dq, ddq

    def pose(self, s: np.ndarray) -> np.ndarray:
        """Tool poses (m, 4, 4)."""
        return self.path.pose(s)


@dataclass(frozen=True, eq=False)
class CartesianSegment(Segment):
    """A Cartesian path with its law and its inverted joint path.

    Attributes: path; profile (u(t), u in m of arc length, rad for pure rotations); joints
    (q(u) Hermite through the inversion knots); slowdown (≥ 1: how much the joints' limits
    stretched the nominal time law); lead_in (moving start: a joint transition from the arm's
    motion onto the path, which it joins at law time ``t_join``), or None.
    """

    path: CartesianPath
    profile: Profile
    joints: HermitePath
    slowdown: float = 1.0
    lead_in: JointTransition | None = None
    t_join: float = 0.0

    @property
    def kind(self) -> SegmentKind:
        return (SegmentKind.LINEAR if self.path.interpolation is Interpolation.LINEAR
                else SegmentKind.CIRCULAR)

    @property
    def duration(self) -> float:
        if self.lead_in is None:
            return self.profile.duration
        return self.lead_in.duration + self.profile.duration - self.t_join

    @property
    def dof(self) -> int:
        return self.joints.q.shape[1]

    @property
    def has_pose(self) -> bool:
        return True

    def as_path(self) -> CartesianJointPath:
        """The inverted joint path q(s) with its tool poses, for :func:`planner.time_optimal`."""
        return CartesianJointPath(self.path, self.joints)

    def with_profile(self, profile: Profile) -> CartesianSegment:
        """The same path and inversion under another time law (used by blending)."""
        return replace(self, profile=profile)

    def sample_many(self, ts: np.ndarray) -> Samples:
        ts = np.asarray(ts, dtype=float)
        law_t = ts if self.lead_in is None else ts - self.lead_in.duration + self.t_join
        u, ud, udd = self.profile.evaluate(np.maximum(law_t, self.t_join))
        q, dq, ddq = self.joints.evaluate(u, 2)
        qd = dq * ud[:, None]
        qdd = dq * udd[:, None] + ddq * (ud * ud)[:, None]
        if self.lead_in is not None:
            # before the join the arm follows the transition; the pose is where it joins
            early = ts < self.lead_in.duration
            if early.any():
                lq, lqd, lqdd = self.lead_in.evaluate(ts[early])
                q[early], qd[early], qdd[early] = lq, lqd, lqdd
        return Samples(ts, q, qd, qdd, self.path.pose(u))


def cartesian_limits(path: CartesianPath, move: Move) -> LawLimits:
    """Nominal bounds on u̇, ü, u⃛ from $LIN_SPD/$ROT_SPD (and their acc/jerk), $SPD_OPT and the
    override; u is arc length (m), or the rotation angle (rad) of a pure rotation."""
    o = move.override
    so, sa, sd = o.speed, o.speed**2 * o.acc, o.speed**2 * o.dec
    sj = o.speed**3 * min(o.acc, o.dec) ** 1.5
    jerk = move.law is MotionLaw.JERK_LIMITED
    if path.is_rotation_only:
        return LawLimits(move.rot_spd * so, move.rot_acc * sa, move.rot_acc * sd,
                         move.rot_jerk * sj if jerk else math.inf)
    lin = (move.lin_spd * so, move.lin_acc * sa, move.lin_acc * sd, move.lin_jerk * sj)
    if path.rotation_angle <= 1e-12 or move.spd_opt is SpeedOption.SPD_LIN:
        chosen = lin
    else:
        k = path.translation / path.rotation_angle  # m of path per rad of rotation
        rot = (move.rot_spd * so * k, move.rot_acc * sa * k, move.rot_acc * sd * k,
               move.rot_jerk * sj * k)
        chosen = rot if move.spd_opt is SpeedOption.SPD_ROT else tuple(
            min(x, y) for x, y in zip(lin, rot, strict=True))
    return LawLimits(chosen[0], chosen[1], chosen[2], chosen[3] if jerk else math.inf)


def _limit_to_joints(robot, joints: HermitePath, law: MotionLaw, lim: LawLimits, v0: float,
                     override) -> tuple[LawLimits, float]:
    """The largest uniform time scaling of ``lim`` under which q̇, q̈ (and q⃛) stay within the
    joint limits along the path; returns (limits, slowdown factor ≥ 1)."""
    vj, aj, dj, jj = joint_limits_for(robot, law, override)
    alim = np.minimum(aj, dj) * LIMIT_MARGIN
    vlim = vj * LIMIT_MARGIN
    u = joints.u
    if u.size >= 2:
        fine = np.concatenate([np.linspace(u[k], u[k + 1], _REFINE, endpoint=False)
                               for k in range(u.size - 1)] + [u[-1:]])
    else:
        fine = u
    d1, d2, d3 = (np.abs(x) for x in joints.evaluate(fine, 3)[1:])
    with np.errstate(divide="ignore"):
        v_joint = float(np.min(np.where(d1 > 0, vlim / d1, np.inf)))
    v = min(lim.v, v_joint)
    slow_v = lim.v / v if v > 0 else math.inf
    acc = max(lim.a, lim.dec)
    vv = max(v, v0)
    usage_a = float(np.max((d1 * acc + d2 * vv * vv) / alim))
    k = max(1.0, math.sqrt(usage_a))
    if law is MotionLaw.JERK_LIMITED:
        jl = jj * LIMIT_MARGIN
        usage_j = float(np.max((d3 * vv**3 + 3.0 * d2 * vv * acc + d1 * lim.j) / jl))
        k = max(k, usage_j ** (1.0 / 3.0))
    out = LawLimits(v / k, lim.a / k**2, lim.dec / k**2, lim.j / k**3)
    return out, max(slow_v * k, 1.0)


def plan_cartesian(robot, move: Move, start: JointState, rate_hz: float = 100.0,
                   singular_tol: float = SINGULAR_TOL) -> CartesianSegment:
    """Plan a LINEAR or CIRCULAR move from the joint state ``start`` (may be moving).

    Args:
        robot: a :class:`planner.robot.RobotLike`.
        move: the request (target pose (4, 4), via for CIRCULAR, speeds, law, override).
        start: current joints q (n,) and, when moving, qd, qdd (n,).
        rate_hz: interpolation rate: about one inversion knot per 1/rate_hz of nominal time.
        singular_tol: smallest accepted singular value of the task Jacobian.

    Raises:
        InvalidMoveError, UnreachableError, SingularityError, JointLimitError,
        DegenerateArcError (all :class:`PlannerError`).
    """
    if move.interpolation is Interpolation.JOINT:
        raise InvalidMoveError("plan_cartesian needs a LINEAR or CIRCULAR move")
    q0 = np.asarray(start.q, dtype=float)
    if q0.shape != (robot.dof,):
        raise InvalidMoveError(f"start joints must have shape ({robot.dof},), got {q0.shape}")
    pose0 = robot.fk(q0)
    if move.interpolation is Interpolation.LINEAR:
        path = LinePath(pose0, move.target, move.orientation)
    else:
        path = ArcPath(pose0, move.via, move.target, move.orientation)
    rows = task_rows(robot.dof)
    qd0 = start.velocity()
    v0 = 0.0
    moving = bool(np.any(qd0 != 0.0) or np.any(start.acceleration() != 0.0))
    if moving and path.length > 0:
        tangent = path.twist(np.array([0.0]))[0, rows]
        twist0 = (robot.jacobian(q0) @ qd0)[rows]
        v0 = max(0.0, float(tangent @ twist0) / float(tangent @ tangent))
    lim = cartesian_limits(path, move)
    nominal = make_profile(move.law, path.length, lim, v0)
    # a null move (same pose) needs one knot: the start itself
    knots = max(math.ceil(nominal.duration * rate_hz), 8) + 1 if path.length > 0 else 1
    u = np.linspace(0.0, path.length, knots)
    joints, _ = invert_path(robot, path, u, q0, singular_tol)
    lim2, slowdown = _limit_to_joints(robot, joints, move.law, lim, 0.0, move.override)
    if v0 > lim2.v:  # faster than the path allows: the lead-in transition brakes instead
        v0 = lim2.v
        nominal = make_profile(move.law, path.length, lim, v0)
    profile = nominal if slowdown == 1.0 else make_profile(move.law, path.length, lim2, v0)
    needed = math.ceil(profile.duration * rate_hz) + 1
    if needed > knots:  # slowed: keep one knot per interpolation tick of the final law
        u = np.linspace(0.0, path.length, needed)
        joints, _ = invert_path(robot, path, u, q0, singular_tol)
        lim2, slowdown = _limit_to_joints(robot, joints, move.law, lim, 0.0, move.override)
        v0 = min(v0, lim2.v)
        profile = make_profile(move.law, path.length, lim2, v0)
    seg = CartesianSegment(path, profile, joints, slowdown)
    if moving and _off_path(seg, start, v0):
        seg = _lead_in(robot, seg, start, move)
    return seg


def _off_path(seg: CartesianSegment, start: JointState, v0: float) -> bool:
    """True when the start velocity/acceleration (n,) is not that of moving along the path at
    v0 with the law's initial path acceleration."""
    dq0, ddq0 = (x[0] for x in seg.joints.evaluate(np.array([0.0]), 2)[1:])
    udd0 = float(seg.profile.evaluate(0.0)[2])
    res_v = start.velocity() - dq0 * v0
    res_a = start.acceleration() - ddq0 * v0 * v0 - dq0 * udd0
    return bool(np.abs(res_v).max() > 1e-9 or np.abs(res_a).max() > 1e-6)


def _lead_in(robot, seg: CartesianSegment, start: JointState, move: Move) -> CartesianSegment:
    """Join the path from the arm's motion: a ruckig joint transition (every joint within its
    velocity, acceleration and jerk limits) onto the path's state at the end of the law's
    speed-up, where the law cruises; then the path is followed exactly."""
    vj, aj, dj, _ = joint_limits_for(robot, MotionLaw.TRAPEZOIDAL, move.override)
    # a jerk bound is needed by ruckig; without a jerk-limited law it is only nominal. (An arm
    # accelerating at its limit near its top speed overshoots that speed by a0²/2j: physics.)
    jj = robot.qddd_max * move.override.speed**3 * (
        1.0 if move.law is MotionLaw.JERK_LIMITED else 100.0)
    t_join = seg.profile.accel_time
    goal = seg.sample(t_join)
    lead = plan_transition(start, JointState(goal.q, goal.qd, goal.qdd), vj, np.minimum(aj, dj),
                           jj)
    out = replace(seg, lead_in=lead, t_join=t_join)
    q = lead.evaluate(np.linspace(0.0, lead.duration, 101))[0]
    check = q[np.argmax(np.abs(q - 0.5 * (robot.q_min + robot.q_max)).max(axis=1))]
    check_joint_limits(robot, check, "transition onto the Cartesian path")
    return out
