"""Test doubles of the interpreter's ports: a fake arm and a fake I/O image on a virtual clock."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from vrc.interpreter.ports import (
    HandAction,
    MotionProgress,
    MotionRejected,
    MotionState,
    MoveRequest,
)
from vrc.interpreter.values import JointPos, Position


class Clock:
    """The virtual clock shared by the fakes and the test driving ``Runtime.step``."""

    def __init__(self):
        self.now = 0.0


@dataclass
class _Motion:
    req: MoveRequest
    start: float
    end: float
    cancelled: bool = False


@dataclass
class FakeArm:
    """Records requests; each motion takes ``move_time`` s after the previous one ends.

    A target Position whose ``cnfg`` is ``'UNREACHABLE'`` is rejected like an IK failure.
    """

    clock: Clock
    move_time: float = 0.5
    hand_time: float = 0.2
    length_mm: float = 100.0
    requests: list[MoveRequest] = field(default_factory=list)
    log: list[str] = field(default_factory=list)
    motions: list[_Motion] = field(default_factory=list)
    hands: list[float] = field(default_factory=list)
    position: Position = field(default_factory=Position)
    #: every submit / hand call in order, as (virtual time s, MoveRequest or (arm, hand, action))
    timeline: list = field(default_factory=list)

    def submit(self, req: MoveRequest) -> int:
        if isinstance(req.target, Position) and req.target.cnfg == "UNREACHABLE":
            raise MotionRejected("outside the workspace")
        start = max([self.clock.now] + [m.end for m in self.motions if not m.cancelled])
        self.requests.append(req)
        self.timeline.append((self.clock.now, req))
        self.log.append(f"move {req.interpolation} {req.kind}")
        self.motions.append(_Motion(req, start, start + self.move_time))
        return len(self.motions) - 1

    def progress(self, motion_id: int) -> MotionProgress:
        m = self.motions[motion_id]
        now = self.clock.now
        if m.cancelled:
            return MotionProgress(MotionState.CANCELLED)
        if now < m.start:
            return MotionProgress(MotionState.PENDING, remaining=m.end - m.start,
                                  to_go=self.length_mm)
        if now >= m.end - 1e-12:
            if isinstance(m.req.target, Position):
                self.position = m.req.target
            return MotionProgress(MotionState.DONE, elapsed=m.end - m.start,
                                  travelled=self.length_mm)
        frac = (now - m.start) / (m.end - m.start)
        return MotionProgress(MotionState.RUNNING, elapsed=now - m.start, remaining=m.end - now,
                              travelled=frac * self.length_mm, to_go=(1 - frac) * self.length_mm)

    def current_position(self, arm: int) -> Position:
        return self.position

    def current_joints(self, arm: int) -> JointPos:
        return JointPos((0.0,) * 6, arm)

    def hand(self, arm: int, hand: int, action: HandAction) -> int:
        self.log.append(f"hand {hand} {action}")
        self.timeline.append((self.clock.now, (arm, hand, action)))
        self.hands.append(self.clock.now + self.hand_time)
        return len(self.hands) - 1

    def hand_done(self, actuation_id: int) -> bool:
        return self.clock.now >= self.hands[actuation_id] - 1e-12

    def hold(self, arm: int) -> None:
        self.log.append("hold")

    def resume(self, arm: int) -> None:
        self.log.append("resume")

    def cancel(self, arm: int, all_motions: bool) -> None:
        self.log.append("cancel all" if all_motions else "cancel current")
        for m in self.motions:
            if m.end > self.clock.now:
                m.cancelled = True

    def lock(self, arm: int, locked: bool) -> None:
        self.log.append("lock" if locked else "unlock")


@dataclass
class FakeIo:
    """The I/O image; ``trace`` records every program write as (time, port, index, value)."""

    clock: Clock
    image: dict = field(default_factory=dict)
    trace: list = field(default_factory=list)

    def read(self, port: str, index: int):
        default = 0 if port in ("$AIN", "$AOUT") else False
        return self.image.get((port, index), default)

    def write(self, port: str, index: int, value) -> None:
        self.image[(port, index)] = value
        self.trace.append((round(self.clock.now, 6), port, index, value))

    def set_input(self, port: str, index: int, value) -> None:
        """The scenario drives an input (not traced as a program write)."""
        self.image[(port, index)] = value


@dataclass
class Planar2RArm(FakeArm):
    """A FakeArm with the kinematics of the planar 2R arm (link lengths ``l1``, ``l2`` mm).

    fk: x = l1 cos q1 + l2 cos(q1 + q2), y = l1 sin q1 + l2 sin(q1 + q2), z = 0, the flange
    rotated by q1 + q2 about z. ik solves x, y of the flange (orientation and z are not
    controllable by a 2R arm and are ignored); ``'E'`` in cnfg picks the q2 < 0 branch.
    """

    l1: float = 400.0
    l2: float = 300.0

    def fk(self, jnt: JointPos, arm: int, tool: Position, uframe: Position) -> Position:
        q1, q2 = (math.radians(v) for v in jnt.values[:2])
        flange = np.eye(4)
        c, s = math.cos(q1 + q2), math.sin(q1 + q2)
        flange[:2, :2] = [[c, -s], [s, c]]
        flange[0, 3] = self.l1 * math.cos(q1) + self.l2 * c
        flange[1, 3] = self.l1 * math.sin(q1) + self.l2 * s
        pose = np.linalg.inv(uframe.matrix()) @ flange @ tool.matrix()
        return Position.from_matrix(pose, "E" if q2 < 0 else "")

    def ik(self, pos: Position, arm: int, tool: Position, uframe: Position) -> JointPos:
        flange = uframe.matrix() @ pos.matrix() @ np.linalg.inv(tool.matrix())
        x, y = flange[0, 3], flange[1, 3]
        c2 = (x * x + y * y - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        if abs(c2) > 1.0:
            raise MotionRejected(f"({x:.1f}, {y:.1f}) mm is out of reach of the 2R arm")
        q2 = math.acos(c2) * (-1.0 if "E" in pos.cnfg else 1.0)
        q1 = math.atan2(y, x) - math.atan2(self.l2 * math.sin(q2), self.l1 + self.l2 * c2)
        return JointPos((math.degrees(q1), math.degrees(q2)), arm)
