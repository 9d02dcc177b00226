"""The interpreter's arm port on a real (simulated) arm: MoveRequests become planned segments.

PDL2 → SI at this boundary: POSITION mm/deg → metres/rotation matrices, JOINTPOS degrees →
radians, speeds already m/s and rad/s, overrides % → fractions. Frames: a POSITION is the TCP in
``$UFRAME``; the planner works on the robot's tool pose in its base frame, so

    pose_base = $BASE⁻¹ · $UFRAME · P · $TOOL⁻¹ · T_tool(robot file)

The pendant override ``$ARM_OVR`` is *not* planned in: it is applied online by time scaling
(:mod:`controller.timescale`); the other speed overrides are planned.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from vrc.controller.errors import ControllerError
from vrc.controller.model.euler import pose_from_pdl
from vrc.controller.motion import EntryState, MotionQueue, Termination, TermType
from vrc.interpreter.ports import (
    ArmData,
    HandAction,
    Interpolation,
    MotionEvent,
    MotionProgress,
    MotionRejected,
    MotionState,
    MoveRequest,
    MoveTarget,
)
from vrc.interpreter.values import UNINIT, JointPos, Position, Vector
from vrc.planner.cartesian import plan_cartesian
from vrc.planner.errors import PlannerError
from vrc.planner.joint import plan_ptp
from vrc.planner.laws import MotionLaw
from vrc.planner.request import Fly, FlyType, Move, OrientationType, Override, SpeedOption
from vrc.planner.request import Interpolation as PlanInterp
from vrc.planner.segment import JointState

__all__ = ["ArmAdapter", "HandState", "pose_of_position"]

_STATE = {EntryState.PENDING: MotionState.PENDING, EntryState.RUNNING: MotionState.RUNNING,
          EntryState.SETTLING: MotionState.RUNNING, EntryState.DONE: MotionState.DONE,
          EntryState.CANCELLED: MotionState.CANCELLED}


def pose_of_position(p: Position) -> np.ndarray:
    """(4, 4) SI transform of a PDL2 POSITION (a new array each call)."""
    key = (p.x, p.y, p.z, p.a, p.e, p.r)
    pose = _POSES.get(key)
    if pose is None:
        if len(_POSES) >= 512:  # a program's positions and frames: a few; a bound all the same
            _POSES.clear()
        pose = _POSES[key] = pose_from_pdl(*key)
    return pose.copy()


#: POSITION (mm, deg) -> its transform: every move converts its target and its three frames
_POSES: dict[tuple, np.ndarray] = {}


def _inv(t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def _tz(d: float) -> np.ndarray:
    t = np.eye(4)
    t[2, 3] = d
    return t


@dataclass
class HandState:
    """A hand's actuation: what it was told, when it will be done (s), done or not."""

    number: int
    action: HandAction
    done_at: float
    done: bool = False


@dataclass(frozen=True)
class _ViaArc:
    """A MOVE CIRCULAR watched for AT VIA: its arc (robot coordinates) and the angle of its
    via point on it, rad."""

    arc: object  # planner.paths.ArcPath
    via_phi: float


class _Replan:
    """One planned move's target and settings, to plan it from any start: the first plan,
    and again from where the arm stopped when the motion before it was cancelled
    (:meth:`MotionQueue._restart_from_hold`). The target stays the one computed when the
    statement ran (a MOVE RELATIVE keeps its destination)."""

    def __init__(self, arm: ArmAdapter, req: MoveRequest, interp: Interpolation,
                 target_pose: np.ndarray, target_q: np.ndarray | None, cnfg: str | None):
        self.arm, self.req, self.interp = arm, req, interp
        self.target_pose, self.target_q, self.cnfg = target_pose, target_q, cnfg
        #: (motion id, request) of a MOVE CIRCULAR watched for AT VIA: its circle follows
        self.via_of: tuple[int, MoveRequest] | None = None

    def plan(self, start_q: np.ndarray):
        """The segment from rest at ``start_q`` (n,) rad (raises the planner's errors)."""
        return self.arm._plan_one(self.req, self.interp, start_q, self.target_pose,
                                  self.target_q, self.cnfg)

    def __call__(self, start_q: np.ndarray):
        """The segment from ``start_q`` (n,) rad, or None when the planner refuses it."""
        try:
            segment = self.plan(start_q)
        except (PlannerError, ControllerError):
            return None
        if self.via_of is not None:
            motion_id, req = self.via_of
            self.arm._via_arcs[motion_id] = self.arm._via_arc(req, start_q)
        return segment


class ArmAdapter:
    """Implements :class:`interpreter.ports.ArmPort` for one arm.

    Args:
        robot: the controller's model (kinematics, limits).
        queue: the motion queue the segments go to.
        measured_q: returns the measured joints (n,) rad.
        hand_time: hand number → actuation time (s).
        on_hand: called ``on_hand(number, action)`` when an actuation completes.
        law: motion law of every move.
    """

    def __init__(self, robot, queue: MotionQueue, measured_q: Callable[[], np.ndarray],
                 hand_time: Callable[[int], float],
                 on_hand: Callable[[int, HandAction], None] | None = None,
                 law: MotionLaw = MotionLaw.TRAPEZOIDAL):
        self.robot = robot
        self.queue = queue
        self._measured_q = measured_q
        self._hand_time = hand_time
        self._on_hand = on_hand
        self.law = law
        self.now = 0.0
        self._hands: dict[int, HandState] = {}
        self._pending: list[HandState] = []  # actuations not done yet (the only ones ticked)
        self._hand_ids = itertools.count(1)
        self.tool_inv = _inv(robot.tool)
        self.requests: list[MoveRequest] = []  # every accepted request, for traces and tests
        self._via_arcs: dict[int, _ViaArc] = {}  # motion id -> circle, for WHEN AT VIA
        #: the segments planned so far, by everything they depend on (a cyclic program moves
        #: between the same positions: each of its moves is planned once)
        self.plans = PlanCache()

    # -- motion ---------------------------------------------------------------------------------
    def submit(self, req: MoveRequest) -> int:
        try:
            planned = self._plan(req)
        except (PlannerError, ControllerError) as exc:
            raise MotionRejected(str(exc)) from None
        term = self._termination(req)
        fly = self._fly(req) if req.fly else None
        motion_id = 0
        start_q = self.queue.end_q
        via = any(h.event is MotionEvent.AT_VIA for h in req.conditions)
        for k, (seg, replan) in enumerate(planned):
            last = k == len(planned) - 1
            motion_id = self.queue.submit(seg, fly if last else Fly(FlyType.FLY_NORM, 100.0),
                                          term, {"request": req, "replan": replan})
            if last and via:
                replan.via_of = (motion_id, req)
        if via:
            self._via_arcs[motion_id] = self._via_arc(req, start_q)
        self.requests.append(req)
        return motion_id

    def _via_arc(self, req: MoveRequest, start_q: np.ndarray) -> _ViaArc:
        """The circle of a MOVE CIRCULAR (robot coordinates) and the angle of its via point."""
        target_pose, _q, _c = self._target(req, start_q, self.robot.fk(start_q))
        if isinstance(req.via, Position):
            via = self._to_robot_pose(req, req.via)
        else:
            via = self.robot.fk(np.radians(np.array(req.via.values, dtype=float)))
        from vrc.planner.paths import ArcPath

        arc = ArcPath(self.robot.fk(start_q), via, target_pose)
        return _ViaArc(arc, arc.angle_of(via[:3, 3]))

    def _via_passed(self, motion_id: int, state: EntryState) -> bool:
        arc = self._via_arcs.get(motion_id)
        if arc is None or state is EntryState.PENDING:
            return False
        if state is not EntryState.RUNNING:
            return True
        pose = self.queue.current_trajectory_pose()
        if pose is None:
            return False
        phi = arc.arc.angle_of(pose[:3, 3])
        if phi > arc.arc.sweep + 0.5 * (2.0 * math.pi - arc.arc.sweep):
            phi = 0.0  # just behind the start (numerically below 0)
        return phi >= arc.via_phi

    def motion_state(self, motion_id: int) -> MotionState:
        """The state of a submitted motion alone (what a MOVE's wait polls every tick)."""
        return _STATE[self.queue.entry(motion_id).state]

    def progress(self, motion_id: int) -> MotionProgress:
        state, elapsed, remaining, travelled, to_go = self.queue.progress(motion_id)
        return MotionProgress(_STATE[state], elapsed, remaining, travelled * 1e3, to_go * 1e3,
                              via_passed=self._via_passed(motion_id, state))

    def current_position(self, arm: int) -> Position:
        # reported in the default frames (identity $BASE / $UFRAME / $TOOL)
        q = self._measured_q()
        return Position.from_matrix(_scale_mm(self.robot.fk(q)), self.robot.config_of(q))

    def current_joints(self, arm: int) -> JointPos:
        return JointPos(tuple(math.degrees(v) for v in self._measured_q()), arm)

    # -- kinematics (POS_TO_JNTP, JNTP_TO_POS, POS_XTRT) -----------------------------------------
    def fk(self, jnt: JointPos, arm: int, tool: Position, uframe: Position) -> Position:
        q = np.radians(np.array(jnt.values, dtype=float))
        if q.shape != (self.robot.dof,):
            raise MotionRejected(f"JOINTPOS has {len(jnt.values)} values, the arm has "
                                 f"{self.robot.dof} joints")
        flange = self.robot.fk(q) @ self.tool_inv
        user = _inv(pose_of_position(uframe)) @ flange @ pose_of_position(tool)
        return Position.from_matrix(_scale_mm(user), self.robot.config_of(q))

    def ik(self, pos: Position, arm: int, tool: Position, uframe: Position) -> JointPos:
        pose = pose_of_position(uframe) @ pose_of_position(pos) @ _inv(pose_of_position(tool)) \
            @ self.robot.tool
        try:
            q = self.robot.ik(pose, pos.cnfg or None, seed=self._measured_q())
        except ControllerError as exc:
            raise MotionRejected(str(exc)) from None
        return JointPos(tuple(math.degrees(v) for v in q), arm)

    # -- hands ----------------------------------------------------------------------------------
    def hand(self, arm: int, hand: int, action: HandAction) -> int:
        hid = next(self._hand_ids)
        self._hands[hid] = state = HandState(hand, action, self.now + self._hand_time(hand))
        self._pending.append(state)
        return hid

    @property
    def actuations(self) -> list[HandState]:
        """Every hand actuation so far, in the order they were started."""
        return list(self._hands.values())

    @property
    def pending_actuations(self) -> tuple[HandState, ...]:
        """The actuations still running, in the order they were started."""
        return tuple(self._pending)

    def hand_done(self, actuation_id: int) -> bool:
        return self._hands[actuation_id].done

    def tick(self, now: float) -> None:
        """Complete hand actuations that are due at ``now`` (s)."""
        self.now = now
        if not self._pending:
            return
        due = [h for h in self._pending if now + 1e-12 >= h.done_at]
        if not due:
            return
        self._pending = [h for h in self._pending if now + 1e-12 < h.done_at]
        for h in due:  # in the order they were started, as before
            h.done = True
            if self._on_hand is not None:
                self._on_hand(h.number, h.action)

    # -- arm data ($NUM_JNT_AXES, $STRK_END_N/P, POS_IN_RANGE, $CRNT_DATA) ----------------------
    def arm_data(self, arm: int) -> ArmData:
        """Joint count, joint kinds and stroke ends (degrees) of the arm."""
        return ArmData(self.robot.dof, (False,) * self.robot.dof,
                       tuple(math.degrees(v) for v in self.robot.q_min),
                       tuple(math.degrees(v) for v in self.robot.q_max))

    def is_moving(self, arm: int) -> bool:
        """True while motion is queued or running."""
        return not self.queue.idle

    # -- holding --------------------------------------------------------------------------------
    def hold(self, arm: int) -> None:
        self.queue.hold()

    def is_held(self, arm: int) -> bool:
        """True from a HOLD (statement or pendant) until START / RESUME."""
        return bool(self.queue.clock.held)

    def resume(self, arm: int) -> None:
        self.queue.start()

    def cancel(self, arm: int, all_motions: bool) -> None:
        self.queue.cancel(all_motions)

    def lock(self, arm: int, locked: bool) -> None:
        self.queue.locked = locked

    # -- planning -------------------------------------------------------------------------------
    def _frames(self, req: MoveRequest) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        v = req.vars
        return pose_of_position(v.base), pose_of_position(v.uframe), pose_of_position(v.tool)

    def _to_robot_pose(self, req: MoveRequest, p: Position) -> np.ndarray:
        base, uframe, tool = self._frames(req)
        return _inv(base) @ uframe @ pose_of_position(p) @ _inv(tool) @ self.robot.tool

    def _plan(self, req: MoveRequest) -> list[tuple[object, _Replan]]:
        """The segments of ``req`` from where the queue ends, each with the way to plan it
        again from another start (CANCEL CURRENT of the motion before it)."""
        start_q = self.queue.end_q
        start_pose = self.robot.fk(start_q)
        if req.kind is MoveTarget.ALONG:
            return self._plan_along(req, start_q)
        target_pose, target_q, cnfg = self._target(req, start_q, start_pose)
        replan = _Replan(self, req, req.interpolation, target_pose, target_q, cnfg)
        return [(replan.plan(start_q), replan)]

    def _plan_along(self, req: MoveRequest, start_q: np.ndarray) -> list:
        planned = []
        q = start_q
        for node in req.target:
            dest = _node_destination(node)
            sub = _replace_target(req, dest)
            sub, interp = _node_settings(sub, node, req.interpolation)
            pose, target_q, cnfg = self._target(sub, q, self.robot.fk(q))
            replan = _Replan(self, sub, interp, pose, target_q, cnfg)
            seg = replan.plan(q)
            planned.append((seg, replan))
            q = seg.sample(seg.duration).q
        if not planned:
            raise ControllerError("MOVE ALONG a path without nodes")
        return planned

    def _target(self, req: MoveRequest, start_q: np.ndarray, start_pose: np.ndarray):
        kind, target = req.kind, req.target
        if kind is MoveTarget.TO and isinstance(target, JointPos):
            q = np.radians(np.array(target.values, dtype=float))
            if q.shape != (self.robot.dof,):
                raise ControllerError(f"JOINTPOS has {len(target.values)} values, the arm has "
                                      f"{self.robot.dof} joints")
            return self.robot.fk(q), q, None
        if kind is MoveTarget.TO:
            if not isinstance(target, Position):
                raise ControllerError(f"cannot move to {type(target).__name__}")
            return self._to_robot_pose(req, target), None, target.cnfg if \
                req.vars.cnfg_care else None
        if kind is MoveTarget.NEAR:
            pose = self._to_robot_pose(req, target) @ _tz(-float(req.by) * 1e-3)
            return pose, None, target.cnfg if req.vars.cnfg_care else None
        if kind is MoveTarget.AWAY:
            return start_pose @ _tz(-float(target) * 1e-3), None, None
        if kind is MoveTarget.RELATIVE:
            if not isinstance(target, Vector):
                raise ControllerError("MOVE RELATIVE needs a VECTOR")
            d = np.array([target.x, target.y, target.z]) * 1e-3
            pose = start_pose.copy()
            frame = (req.frame or "BASE").upper()
            if frame == "TOOL":
                pose[:3, 3] += start_pose[:3, :3] @ d
            elif frame == "UFRAME":
                _, uframe, _ = self._frames(req)
                pose[:3, 3] += uframe[:3, :3] @ d
            else:
                pose[:3, 3] += d
            return pose, None, None
        if kind is MoveTarget.ABOUT:
            return self._about(req, start_pose), None, None
        raise ControllerError(f"MOVE {kind.value} is not supported in vrc")

    def _about(self, req: MoveRequest, start_pose: np.ndarray) -> np.ndarray:
        """MOVE ABOUT axis BY angle IN frame: the tool turned by ``req.by`` degrees about
        ``axis`` through the TCP of ``$TOOL``, which stays where it is; the axis is read in
        the tool's own axes (TOOL), ``$UFRAME``'s (UFRAME) or ``$BASE``'s (BASE). Returns the
        robot pose (4, 4) to reach, as :meth:`_to_robot_pose` gives one."""
        axis = req.target
        if not isinstance(axis, Vector):
            raise ControllerError("MOVE ABOUT needs a VECTOR axis")
        a = np.array([axis.x, axis.y, axis.z], dtype=float)
        norm = float(np.linalg.norm(a))
        if norm == 0.0:
            raise ControllerError("MOVE ABOUT: the axis is the zero vector")
        turn = _axis_angle(a / norm, math.radians(float(req.by or 0.0)))
        base, uframe, tool = self._frames(req)
        tcp = start_pose @ _inv(self.robot.tool) @ tool  # the user's TCP, robot coordinates
        frame = (req.frame or "BASE").upper()
        if frame == "TOOL":
            tcp[:3, :3] = tcp[:3, :3] @ turn
        else:
            if frame == "UFRAME":
                r = (_inv(base) @ uframe)[:3, :3]
                turn = r @ turn @ r.T  # the same turn, its axis seen in robot coordinates
            tcp[:3, :3] = turn @ tcp[:3, :3]
        return tcp @ _inv(tool) @ self.robot.tool

    def _plan_one(self, req: MoveRequest, interp: Interpolation, start_q: np.ndarray,
                  target_pose: np.ndarray, target_q: np.ndarray | None, cnfg: str | None):
        """The planned segment of one move from rest at ``start_q`` (n,) rad, from the plan
        cache when the same move was planned before (:class:`PlanCache`)."""
        v = req.vars
        override = Override(speed=_fraction(v.gen_ovr * v.arm_spd_ovr * v.prog_spd_ovr, 3),
                            acc=_fraction(v.arm_acc_ovr * v.prog_acc_ovr, 2),
                            dec=_fraction(v.arm_dec_ovr * v.prog_dec_ovr, 2))
        key = self._plan_key(req, interp, start_q, target_pose, target_q, cnfg, override)
        segment = self.plans.get(key)
        if segment is None:
            segment = self._plan_new(req, interp, start_q, target_pose, target_q, cnfg, override)
            self.plans.put(key, segment)
        return segment

    def _plan_key(self, req: MoveRequest, interp: Interpolation, start_q: np.ndarray,
                  target_pose: np.ndarray, target_q: np.ndarray | None, cnfg: str | None,
                  override: Override) -> tuple:
        """Everything a plan of :meth:`_plan_new` depends on (the robot and law are the
        adapter's own): the start joints, the target (pose, joints, configuration), the
        overrides and, for LINEAR / CIRCULAR, the via pose, speeds and orientation options."""
        v = req.vars
        key = (interp, self.law, _bytes(start_q), _bytes(target_pose), _bytes(target_q), cnfg,
               bool(v.cnfg_care), override)
        if interp is Interpolation.JOINT:
            return key
        return (*key, _bytes(self._via_pose(req)), max(v.lin_spd, 1e-6), max(v.rot_spd, 1e-6),
                _spd_opt(v.spd_opt), _ornt(v.ornt_type))

    def _via_pose(self, req: MoveRequest) -> np.ndarray | None:
        if req.via is not None and isinstance(req.via, Position):
            return self._to_robot_pose(req, req.via)
        if req.via is not None:
            return self.robot.fk(np.radians(np.array(req.via.values, dtype=float)))
        return None

    def _plan_new(self, req: MoveRequest, interp: Interpolation, start_q: np.ndarray,
                  target_pose: np.ndarray, target_q: np.ndarray | None, cnfg: str | None,
                  override: Override):
        v = req.vars
        start = JointState(np.array(start_q, dtype=float))
        if interp is Interpolation.JOINT:
            if target_q is None:
                target_q = self.robot.ik(target_pose, cnfg or None, seed=start_q,
                                         cnfg_care=v.cnfg_care)
            return plan_ptp(self.robot, start.q, target_q, self.law, override)
        via = self._via_pose(req)
        move = Move(
            interpolation=PlanInterp.LINEAR if interp is Interpolation.LINEAR
            else PlanInterp.CIRCULAR,
            target=target_pose, via=via, law=self.law,
            lin_spd=max(v.lin_spd, 1e-6), rot_spd=max(v.rot_spd, 1e-6),
            spd_opt=_spd_opt(v.spd_opt), orientation=_ornt(v.ornt_type), override=override,
            cnfg=cnfg)
        return plan_cartesian(self.robot, move, start)

    @staticmethod
    def _termination(req: MoveRequest) -> Termination:
        v = req.vars
        try:
            kind = TermType(v.term_type.upper())
        except ValueError:
            kind = TermType.COARSE
        tol = v.tol_coarse if kind is TermType.COARSE else v.tol_fine
        return Termination(kind, tol * 1e-3, max(v.tol_tout, 0.0) * 1e-3)

    @staticmethod
    def _fly(req: MoveRequest) -> Fly:
        v = req.vars
        kind = FlyType.FLY_CART if v.fly_type.upper() == "FLY_CART" else FlyType.FLY_NORM
        return Fly(kind, min(max(v.fly_per, 0.0), 100.0), max(v.fly_dist, 0.0) * 1e-3)


class PlanCache:
    """Planned segments by their inputs (:meth:`ArmAdapter._plan_key`), the ``size`` most
    recently used kept. A segment is immutable, so one plan serves every repetition of its
    move; a plan from rest depends only on the key (the same inputs give the same floats), so
    a cached plan is exactly the plan the planner would make again."""

    def __init__(self, size: int = 256):
        self.size = size
        self._plans: dict[tuple, object] = {}
        self.hits = 0
        self.misses = 0

    def get(self, key: tuple):
        """The segment planned for ``key``, or None."""
        segment = self._plans.pop(key, None)
        if segment is None:
            self.misses += 1
            return None
        self._plans[key] = segment  # most recently used last
        self.hits += 1
        return segment

    def put(self, key: tuple, segment) -> None:
        self._plans[key] = segment
        while len(self._plans) > self.size:
            del self._plans[next(iter(self._plans))]


def _bytes(a: np.ndarray | None) -> bytes | None:
    """The exact value of a float array as a hashable key (None stays None)."""
    return None if a is None else np.ascontiguousarray(a, dtype=float).tobytes()


def _axis_angle(u: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) of ``angle`` rad about the unit vector ``u`` (Rodrigues)."""
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _fraction(product: float, factors: int) -> float:
    return min(max(product / 100.0**factors, 1e-3), 1.0)


def _spd_opt(name: str) -> SpeedOption:
    name = (name or "").upper()
    return {"SPD_LIN": SpeedOption.SPD_LIN, "SPD_ROT": SpeedOption.SPD_ROT}.get(
        name, SpeedOption.SPD_CONST)


def _ornt(name: str) -> OrientationType:
    return OrientationType.EUL_WORLD if (name or "").upper() == "EUL_WORLD" else \
        OrientationType.RS_WORLD


def _scale_mm(pose: np.ndarray) -> np.ndarray:
    out = pose.copy()
    out[:3, 3] *= 1e3
    return out


def _node_field(node, key: str):
    """A field of a path node (a PdlRecord, or a mapping in tests); None when absent or not
    assigned."""
    fields = getattr(node, "fields", node)
    try:
        value = fields.get(key) if hasattr(fields, "get") else getattr(node, key)
    except (KeyError, AttributeError):
        return None
    return None if value is UNINIT else value


def _node_destination(node):
    """$MAIN_POS or $MAIN_JNTP of a path node record."""
    for key in ("$MAIN_POS", "$MAIN_JNTP"):
        value = _node_field(node, key)
        if value is not None:
            return value
    raise ControllerError("path node has neither $MAIN_POS nor $MAIN_JNTP")


#: $MOVE_TYPE values of a path node (JOINT 10, LINEAR 11, CIRCULAR 12; SEG_VIA 13 unplanned)
_NODE_MOVE_TYPE = {10: Interpolation.JOINT, 11: Interpolation.LINEAR,
                   12: Interpolation.CIRCULAR}


def _node_settings(req: MoveRequest, node, interp: Interpolation):
    """The request and interpolation of one node: its own $MOVE_TYPE, $LIN_SPD and $SEG_OVR
    (a % of the programmed speed) take precedence over the MOVE statement's."""
    from dataclasses import replace

    move_type = _node_field(node, "$MOVE_TYPE")
    if move_type is not None:
        if move_type not in _NODE_MOVE_TYPE:
            raise ControllerError(f"path node $MOVE_TYPE {move_type} is not supported in vrc")
        interp = _NODE_MOVE_TYPE[move_type]
    v = req.vars
    lin_spd = _node_field(node, "$LIN_SPD")
    seg_ovr = _node_field(node, "$SEG_OVR")
    if lin_spd is not None:
        v = replace(v, lin_spd=float(lin_spd))
    if seg_ovr is not None and 0 < seg_ovr <= 100:
        v = replace(v, prog_spd_ovr=v.prog_spd_ovr * float(seg_ovr) / 100.0)
    return replace(req, vars=v), interp


def _replace_target(req: MoveRequest, dest) -> MoveRequest:
    from dataclasses import replace

    return replace(req, kind=MoveTarget.TO, target=dest)
