"""Fly-by blending: queued segments joined without a stop into one :class:`Trajectory`.

Segment i+1 starts before segment i has ended; during the overlap τ the two motions are
superposed (the classic over-fly): in joint space, q = q_i(t) + q_{i+1}(t − t_a) − q_corner,
or — when both are Cartesian — in Cartesian space, p = p_i + p_{i+1} − p_corner and
R = (R_{i+1} R_cornerᵀ) R_i, inverted at plan time. Position and velocity are continuous by
construction (each motion starts / ends at rest at the corner).

  * FLY_NORM: τ = $FLY_PER % of segment i's deceleration, at most segment i+1's speed-up;
    at 100 % two collinear Cartesian segments at the same speed blend with no dip at all.
  * FLY_CART: τ is also limited so that the blend stays within $FLY_DIST of the corner:
    for two lines |Δp_i + Δp_{i+1}| ≤ d·max(1, |t_{i+1} − t_i|) with d the path length each
    covers during τ (checked, and through forward kinematics for joint-space blends).

Every blend is verified on dense samples against the joint velocity and acceleration limits
(and jerk, for joint-space blends of two jerk-limited laws).
If the superposed accelerations exceed them, both motions' acceleration at the corner is
lowered; a velocity excess shortens τ; as the last resort the arm stops at the corner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
from vrc.planner.cartesian import CartesianSegment
from vrc.planner.errors import InvalidMoveError, PlannerError
from vrc.planner.hermite import HermitePath
from vrc.planner.inversion import invert_poses
from vrc.planner.laws import LawLimits, MotionLaw, make_profile
from vrc.planner.request import Fly, FlyType
from vrc.planner.segment import Samples, Segment, SegmentKind

__all__ = ["BlendInfo", "BlendKind", "Trajectory", "join"]

_CHECK_RATE = 2000.0  # Hz: verification density in a blend window
_KNOT_RATE = 400.0  # Hz: inversion knots of a Cartesian blend


class BlendKind(Enum):
    """How a junction was made."""

    STOP = "stop"
    JOINT = "joint"
    CARTESIAN = "cartesian"


@dataclass(frozen=True)
class BlendInfo:
    """Junction i (between segments i and i+1): kind, overlap τ (s), start time in the
    trajectory (s), the largest TCP distance from the corner during the blend (m; NaN when not
    computed), and how much the corner accelerations were lowered (1 = not)."""

    index: int
    kind: BlendKind
    overlap: float
    start: float
    corner_distance: float
    accel_scale: float = 1.0


@dataclass(frozen=True, eq=False)
class _Piece:
    t0: float
    t1: float
    kind: BlendKind  # STOP = a single segment
    a: Segment
    off_a: float
    b: Segment | None = None
    off_b: float = 0.0
    corner_q: np.ndarray | None = None
    knots: HermitePath | None = None


@dataclass(frozen=True, eq=False)
class Trajectory(Segment):
    """Segments joined by blends; sampled like one segment from t = 0."""

    segments: tuple[Segment, ...]
    offsets: tuple[float, ...]
    blends: tuple[BlendInfo, ...]
    pieces: tuple[_Piece, ...]
    kind: SegmentKind = SegmentKind.TRAJECTORY

    @property
    def duration(self) -> float:
        return self.pieces[-1].t1

    @property
    def dof(self) -> int:
        return self.segments[0].dof

    @property
    def has_pose(self) -> bool:
        return all(s.has_pose for s in self.segments)

    def sample_many(self, ts: np.ndarray) -> Samples:
        ts = np.asarray(ts, dtype=float)
        m, n = ts.size, self.dof
        q, qd, qdd = np.zeros((m, n)), np.zeros((m, n)), np.zeros((m, n))
        pose = np.zeros((m, 4, 4)) if self.has_pose else None
        starts = np.array([p.t0 for p in self.pieces])
        idx = np.clip(np.searchsorted(starts, ts, side="right") - 1, 0, len(self.pieces) - 1)
        for k in np.unique(idx):
            sel = idx == k
            s = _sample_piece(self.pieces[k], ts[sel])
            q[sel], qd[sel], qdd[sel] = s.q, s.qd, s.qdd
            if pose is not None:
                pose[sel] = s.pose
        return Samples(ts, q, qd, qdd, pose)


def _sample_piece(p: _Piece, ts: np.ndarray) -> Samples:
    if p.kind is BlendKind.STOP:
        return p.a.sample_many(ts - p.off_a)
    sa = p.a.sample_many(ts - p.off_a)
    sb = p.b.sample_many(ts - p.off_b)
    if p.kind is BlendKind.JOINT:
        pose = None
        if sa.pose is not None and sb.pose is not None:
            pose = _sum_poses(sa.pose, sb.pose, p.a.sample(p.a.duration).pose)
        return Samples(ts, sa.q + sb.q - p.corner_q, sa.qd + sb.qd, sa.qdd + sb.qdd, pose)
    q, qd, qdd = p.knots.evaluate(ts, 2)
    return Samples(ts, q, qd, qdd, _sum_poses(sa.pose, sb.pose, p.a.sample(p.a.duration).pose))


def _sum_poses(pa: np.ndarray, pb: np.ndarray, corner: np.ndarray) -> np.ndarray:
    """Superposed poses (m, 4, 4): p = p_a + p_b − p_c, R = (R_b R_cᵀ) R_a."""
    out = np.zeros_like(pa)
    out[:, :3, 3] = pa[:, :3, 3] + pb[:, :3, 3] - corner[:3, 3]
    out[:, :3, :3] = pb[:, :3, :3] @ corner[:3, :3].T @ pa[:, :3, :3]
    out[:, 3, 3] = 1.0
    return out


# -- planning -----------------------------------------------------------------------------------
def _retimed(seg: Segment, acc_scale: float, dec_scale: float, jerk_scale: float = 1.0
             ) -> Segment:
    """``seg`` with its law's acceleration (start), deceleration (end) and jerk bounds scaled."""
    p = seg.profile
    lim = p.limits
    new = LawLimits(lim.v, lim.a * acc_scale, lim.dec * dec_scale,
                    lim.j * min(acc_scale, dec_scale) ** 1.5 * jerk_scale)
    return replace(seg, profile=make_profile(p.law, p.length, new, p.v0))


def _time_to_cover(seg: CartesianSegment, dist: float, from_end: bool) -> float:
    """Time (s) the segment takes to cover its first (or last) ``dist`` m of path."""
    if seg.path.is_rotation_only:
        return math.inf
    ts = np.linspace(0.0, seg.duration, 4001)
    u = seg.profile.evaluate(ts)[0]
    if from_end:
        k = np.searchsorted(u, seg.path.length - dist, side="left")
        return seg.duration - float(ts[min(k, ts.size - 1)])
    k = np.searchsorted(u, dist, side="right") - 1
    return float(ts[max(k, 0)])


def _overlap(s1: Segment, s2: Segment, fly: Fly, both_cart: bool) -> float:
    tau_max = min(s1.profile.decel_time, s2.profile.accel_time, s1.duration, s2.duration)
    if fly.type is FlyType.FLY_NORM:
        return min(fly.percent / 100.0 * s1.profile.decel_time, tau_max)
    if fly.distance <= 0.0:
        return 0.0
    if both_cart:
        t1 = s1.path.tangent(np.array([s1.path.length]))[0]
        t2 = s2.path.tangent(np.array([0.0]))[0]
        d = fly.distance / max(1.0, float(np.linalg.norm(t2 - t1)))
        if s1.kind is SegmentKind.CIRCULAR or s2.kind is SegmentKind.CIRCULAR:
            d = fly.distance / 2.0  # arcs: |Δp| ≤ path length covered, on each side
        return min(tau_max, _time_to_cover(s1, d, True), _time_to_cover(s2, d, False))
    return tau_max


def _cartesian_blend(robot, s1: CartesianSegment, s2: CartesianSegment, t_a: float
                     ) -> HermitePath:
    """Invert the superposed Cartesian motion on [t_a, T1] (seg-1 time) at _KNOT_RATE."""
    T1 = s1.duration
    kk = max(math.ceil((T1 - t_a) * _KNOT_RATE), 8) + 1
    ts = np.linspace(t_a, T1, kk)
    u1, ud1, _ = s1.profile.evaluate(ts)
    u2, ud2, _ = s2.profile.evaluate(ts - t_a)
    corner = s1.path.pose(np.array([s1.path.length]))[0]
    pa, pb = s1.path.pose(u1), s2.path.pose(u2)
    poses = _sum_poses(pa, pb, corner)
    tw1 = s1.path.twist(u1) * ud1[:, None]
    tw2 = s2.path.twist(u2) * ud2[:, None]
    rel = pb[:, :3, :3] @ corner[:3, :3].T  # R_b R_cᵀ
    twists = np.concatenate([tw1[:, :3] + tw2[:, :3],
                             tw2[:, 3:] + np.einsum("kij,kj->ki", rel, tw1[:, 3:])], axis=1)
    q_start = s1.sample(t_a).q

    def where(t: float) -> str:
        return f"in the fly-by blend at t = {t:.3f} s of the first segment"

    knots, _ = invert_poses(robot, ts, poses, twists, q_start, where)
    if kk >= 3:  # second derivative in time = joint acceleration (the FD of the velocities)
        knots = replace(knots, ddq=np.gradient(knots.dq, ts, axis=0, edge_order=2))
    return knots


def _jerk_limited(seg: Segment) -> bool:
    return seg.profile.law is MotionLaw.JERK_LIMITED


def _check(robot, s1: Segment, s2: Segment, t_a: float, knots: HermitePath | None
           ) -> tuple[float, float, float, np.ndarray]:
    """(velocity, acceleration and — joint blends of two jerk-limited laws — jerk ratio, and the
    q samples) of the blend against the joint limits."""
    T1 = s1.duration
    m = max(math.ceil((T1 - t_a) * _CHECK_RATE), 16) + 1
    ts = np.linspace(t_a, T1, m)
    rj = 0.0
    if knots is None:
        a, b = s1.sample_many(ts), s2.sample_many(ts - t_a)
        q, qd, qdd = a.q + b.q - s1.sample(T1).q, a.qd + b.qd, a.qdd + b.qdd
        if _jerk_limited(s1) and _jerk_limited(s2):
            jerk = np.abs(np.diff(qdd, axis=0)) / (ts[1] - ts[0])
            rj = float(np.max(jerk / robot.qddd_max))
    else:
        q, qd, qdd = knots.evaluate(ts, 2)
    rv = float(np.max(np.abs(qd) / robot.qd_max))
    ra = float(np.max(np.abs(qdd) / robot.qdd_max))
    return rv, ra, rj, q


def join(robot, segments: list[Segment], flys: list[Fly | None]) -> Trajectory:
    """Join consecutive segments (each starting where the previous ends) into a Trajectory.

    Args:
        robot: a :class:`planner.robot.RobotLike` (limits, fk, inversion of Cartesian blends).
        segments: planned segments (JointSegment / CartesianSegment), at least one.
        flys: ``len(segments) − 1`` entries: the fly settings of segment i's MOVEFLY, or None
            to stop at its target.

    Raises:
        InvalidMoveError: a segment does not start where the previous one ends.
    """
    segs = list(segments)
    if not segs:
        raise InvalidMoveError("nothing to join")
    if len(flys) != len(segs) - 1:
        raise InvalidMoveError(f"{len(segs)} segments need {len(segs) - 1} fly settings, "
                               f"got {len(flys)}")
    for i in range(len(segs) - 1):
        gap = np.abs(segs[i + 1].sample(0.0).q - segs[i].sample(segs[i].duration).q).max()
        if gap > 1e-6:
            raise InvalidMoveError(f"segment {i + 2} does not start where segment {i + 1} ends "
                                   f"(joint gap {gap:.3g} rad)")
    taus = [0.0] * (len(segs) - 1)
    kinds = [BlendKind.STOP] * (len(segs) - 1)
    knots: list[HermitePath | None] = [None] * (len(segs) - 1)
    dists = [math.nan] * (len(segs) - 1)
    scales = [1.0] * (len(segs) - 1)
    for i, fly in enumerate(flys):
        if fly is None:
            continue
        result = _plan_blend(robot, segs, i, fly)
        if result is not None:
            taus[i], kinds[i], knots[i], dists[i], scales[i] = result
    # junction i+1 may have re-timed segment i+1's end (and with it, for short moves, its
    # speed-up): re-verify those blends
    for i in range(len(segs) - 1):
        if kinds[i] is BlendKind.STOP or i + 1 >= len(scales) or scales[i + 1] == 1.0:
            continue
        s1, s2 = segs[i], segs[i + 1]
        t_a = s1.duration - taus[i]
        if kinds[i] is BlendKind.CARTESIAN:
            knots[i] = _cartesian_blend(robot, s1, s2, t_a)
        rv, ra, rj, _ = _check(robot, s1, s2, t_a, knots[i])
        if max(rv, ra, rj) > 1.0 + 1e-9:
            taus[i], kinds[i], knots[i] = 0.0, BlendKind.STOP, None
    return _assemble(segs, taus, kinds, knots, dists, scales)


def _plan_blend(robot, segs: list[Segment], i: int, fly: Fly):
    """Try to blend junction i (may re-time segs[i] and segs[i+1] in place)."""
    s1, s2 = segs[i], segs[i + 1]
    if getattr(s2, "lead_in", None) is not None or s1.profile.limits is None:
        return None
    both_cart = isinstance(s1, CartesianSegment) and isinstance(s2, CartesianSegment) \
        and s1.lead_in is None
    scale = 1.0
    corner_p = robot.fk(s1.sample(s1.duration).q)[:3, 3]
    shrink = 1.0
    for _ in range(10):
        tau = _overlap(s1, s2, fly, both_cart) * shrink
        if tau <= 1e-9:
            return None
        t_a = s1.duration - tau
        try:
            kn = _cartesian_blend(robot, s1, s2, t_a) if both_cart else None
        except PlannerError:
            return None  # the superposed path is not invertible: stop at the corner instead
        rv, ra, rj, q = _check(robot, s1, s2, t_a, kn)
        dist = math.nan
        if fly.type is FlyType.FLY_CART or not both_cart:
            step = max(1, q.shape[0] // 64)
            tcp = np.array([robot.fk(x)[:3, 3] for x in q[::step]])
            dist = float(np.linalg.norm(tcp - corner_p, axis=1).max())
            if fly.type is FlyType.FLY_CART and dist > 0.995 * fly.distance:  # 64 samples
                shrink *= 0.8 * fly.distance / dist
                continue
        if ra > 1.0 + 1e-9:  # superposed accelerations: lower both at the corner
            f = 0.98 / ra
            scale *= f
            s1, s2 = _retimed(s1, 1.0, f), _retimed(s2, f, 1.0)
            continue
        if rj > 1.0 + 1e-9:  # superposed jerks of two jerk-limited laws
            f = 0.98 / rj
            s1, s2 = _retimed(s1, 1.0, 1.0, f), _retimed(s2, 1.0, 1.0, f)
            continue
        if rv > 1.0 + 1e-9:
            shrink *= 0.7
            continue
        if s1.duration + s2.duration - tau >= segs[i].duration + segs[i + 1].duration:
            return None  # the gentler corner costs more time than a stop saves
        segs[i], segs[i + 1] = s1, s2
        kind = BlendKind.CARTESIAN if both_cart else BlendKind.JOINT
        return tau, kind, kn, dist, scale
    return None


def _assemble(segs, taus, kinds, knots, dists, scales) -> Trajectory:
    offsets = [0.0]
    for i in range(len(segs) - 1):
        offsets.append(offsets[i] + segs[i].duration - taus[i])
    pieces: list[_Piece] = []
    blends = []
    for i, seg in enumerate(segs):
        o = offsets[i]
        start = o + (taus[i - 1] if i > 0 else 0.0)
        end = o + seg.duration - (taus[i] if i < len(segs) - 1 else 0.0)
        pieces.append(_Piece(start, end, BlendKind.STOP, seg, o))
        if i < len(segs) - 1:
            blends.append(BlendInfo(i, kinds[i], taus[i], end, dists[i], scales[i]))
            if kinds[i] is not BlendKind.STOP:
                corner = seg.sample(seg.duration).q
                kn = knots[i]
                if kn is not None:  # knots are in segment-i time: shift to trajectory time
                    kn = replace(kn, u=kn.u + o)
                pieces.append(_Piece(end, o + seg.duration, kinds[i], seg, o, segs[i + 1],
                                     offsets[i + 1], corner, kn))
    return Trajectory(tuple(segs), tuple(offsets), tuple(blends), tuple(pieces))
