"""Entry points: pose targets through IK, moving JOINT starts, queues with fly-by, Protocol."""

from __future__ import annotations

import numpy as np
import pytest
from vrc.planner import (
    Fly,
    Interpolation,
    JointState,
    Move,
    PlannerError,
    RobotLike,
    UnreachableError,
    plan_move,
    plan_moves,
)

from tests.planner.conftest import ROBOTS, ready, robot


@pytest.mark.parametrize("name", ROBOTS)
def test_model_satisfies_the_protocol(name):
    assert isinstance(robot(name), RobotLike)


def test_joint_move_to_a_pose_uses_the_configuration():
    r = robot("puma560")
    q0 = ready(r)
    q1 = q0 + np.array([0.3, -0.2, 0.2, 0.4, 0.3, -0.5])
    pose = r.fk(q1)
    seg = plan_move(r, Move(Interpolation.JOINT, pose, cnfg=r.config_of(q1)), JointState(q0))
    end = seg.sample(seg.duration)
    assert r.fk(end.q) == pytest.approx(pose, abs=1e-9)
    far = pose.copy()
    far[:3, 3] += (2.0, 0.0, 0.0)
    with pytest.raises(UnreachableError, match="mm"):
        plan_move(r, Move(Interpolation.JOINT, far), JointState(q0))


def test_joint_move_from_a_moving_state_is_continuous():
    r = robot("industrial6")
    q0 = ready(r)
    first = plan_move(r, Move(Interpolation.JOINT, q0 + 0.5), JointState(q0))
    mid = first.sample(0.5 * first.duration)
    seg = plan_move(r, Move(Interpolation.JOINT, q0 - 0.2), JointState(mid.q, mid.qd, mid.qdd))
    s0 = seg.sample(0.0)
    assert s0.q == pytest.approx(mid.q) and s0.qd == pytest.approx(mid.qd)
    s = seg.sample_many(seg.times(1000.0))
    assert np.all(np.abs(np.diff(s.qd, axis=0)) <= r.qdd_max / 1000.0 * (1 + 1e-6))
    assert s.q[-1] == pytest.approx(q0 - 0.2, abs=1e-9)


def test_queue_of_mixed_moves_with_fly():
    r = robot("puma560")
    q0 = ready(r)
    p1 = r.fk(q0)
    p1[:3, 3] += (-0.1, 0.05, 0.0)
    p2 = p1.copy()
    p2[:3, 3] += (0.0, 0.0, 0.1)
    moves = [Move(Interpolation.JOINT, q0 + 0.1, fly=Fly()),
             Move(Interpolation.LINEAR, p1, fly=Fly()),
             Move(Interpolation.LINEAR, p2)]
    tr = plan_moves(r, moves, JointState(q0))
    assert len(tr.blends) == 2
    s = tr.sample_many(tr.times(1000.0))
    assert np.all(np.abs(np.diff(s.qd, axis=0)) <= r.qdd_max / 1000.0 * (1 + 1e-6))
    assert r.fk(s.q[-1]) == pytest.approx(p2, abs=1e-9)


def test_bad_requests_are_planner_errors():
    r = robot("planar2r")
    with pytest.raises(PlannerError):
        Move(Interpolation.LINEAR, np.zeros(2))
    with pytest.raises(PlannerError):
        Move(Interpolation.JOINT, np.array([np.nan, 0.0]))
    with pytest.raises(PlannerError):
        Move(Interpolation.CIRCULAR, np.eye(4))
    with pytest.raises(PlannerError):
        Move(Interpolation.JOINT, np.zeros(2), lin_spd=-1.0)
    with pytest.raises(PlannerError):
        Fly(percent=150.0)
    with pytest.raises(PlannerError):
        plan_move(r, Move(Interpolation.JOINT, np.zeros(3)), JointState(np.zeros(2)))
    with pytest.raises(PlannerError):
        plan_moves(r, [], JointState(np.zeros(2)))


def test_null_moves_take_no_time():
    r = robot("puma560")
    q0 = ready(r)
    lin = plan_move(r, Move(Interpolation.LINEAR, r.fk(q0)), JointState(q0))
    ptp = plan_move(r, Move(Interpolation.JOINT, q0), JointState(q0))
    for seg in (lin, ptp):
        assert seg.duration == 0.0
        s = seg.sample(0.5)
        assert s.q == pytest.approx(q0) and np.all(s.qd == 0.0)
