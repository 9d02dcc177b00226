"""Inverse kinematics round trips, configuration strings, unreachable poses, DLS fallback."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from vrc.controller.errors import UnreachableError
from vrc.controller.model import Robot, builtin_names, load_robot, load_spec


@pytest.mark.parametrize("name", builtin_names())
def test_round_trip_1000_random_configurations(name):
    robot = load_robot(name)
    rng = np.random.default_rng(11)
    qs = rng.uniform(robot.q_min, robot.q_max, (1000, robot.dof))
    seen = set()
    for q in qs:
        pose = robot.fk(q)
        cnfg = robot.config_of(q)
        seen.add(cnfg.split(" T")[0] if cnfg else "")
        q2 = robot.ik(pose, cnfg)
        pose2 = robot.fk(q2)
        np.testing.assert_allclose(pose2[:3, 3], pose[:3, 3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(pose2[:3, :3], pose[:3, :3], rtol=0, atol=1e-9)
        assert robot.config_of(q2) == cnfg
        assert np.all(q2 >= robot.q_min - 1e-12) and np.all(q2 <= robot.q_max + 1e-12)
    # all branches were exercised: 8 for a spherical wrist, 2 for the 2R arm
    expected = 2 if robot.dof == 2 else 8
    assert len({s.replace("T", "") for s in seen}) >= expected


@pytest.mark.parametrize("name", ["puma560", "industrial6"])
def test_all_eight_branches_of_one_pose(name):
    """The eight S/E/W combinations give eight distinct solutions of one pose (those inside the
    joint limits), each reporting the flags it was asked for."""
    robot = load_robot(name)
    pose = robot.fk(np.radians([-60, 30, -40, 100, 40, 50]))
    solutions = {}
    for flags in ("", "S", "E", "W", "S E", "S W", "E W", "S E W"):
        # "T2:0" makes the string non-empty, so that no flag means "flag clear", not "any"
        try:
            q = robot.ik(pose, (flags + " T2:0").strip())
        except UnreachableError as exc:
            assert "joint limit" in str(exc) or "out of reach" in str(exc)
            continue
        np.testing.assert_allclose(robot.fk(q), pose, atol=1e-9)
        got = {f for f in robot.config_of(q).split() if not f.startswith("T")}
        assert got == set(flags.split())
        solutions[flags] = q
    assert len(solutions) >= 4
    assert len({tuple(np.round(q, 6)) for q in solutions.values()}) == len(solutions)


def test_turn_flags_are_respected():
    robot = load_robot("industrial6")  # J4 and J6 turn more than ±180°
    q = np.radians([10, 40, -60, 200, 30, -200])
    cnfg = robot.config_of(q)
    assert "T1:1" in cnfg and "T2:-1" in cnfg
    q2 = robot.ik(robot.fk(q), cnfg)
    np.testing.assert_allclose(q2, q, atol=1e-9)
    # asking for turn 0 on axis 4 gives the same pose 360° away
    q3 = robot.ik(robot.fk(q), cnfg.replace("T1:1", "T1:0"))
    assert q3[3] == pytest.approx(q[3] - 2 * math.pi)
    np.testing.assert_allclose(robot.fk(q3), robot.fk(q), atol=1e-9)


def test_seed_selects_the_nearest_branch():
    robot = load_robot("puma560")
    q = np.radians([10, 40, -60, 20, -30, 40])  # a flipped wrist
    pose = robot.fk(q)
    np.testing.assert_allclose(robot.ik(pose, None, seed=q + 0.01), q, atol=1e-9)


def test_unreachable_poses_raise_with_reason():
    robot = load_robot("puma560")
    pose = np.eye(4)
    pose[:3, 3] = (2.0, 0.0, 0.7)
    with pytest.raises(UnreachableError, match=r"out of reach by \d+\.\d mm"):
        robot.ik(pose)
    arm = load_robot("planar2r")
    pose[:3, 3] = (1.5, 0.0, 0.0)
    with pytest.raises(UnreachableError, match=r"out of reach by 600\.0 mm"):
        arm.ik(pose)
    pose[:3, 3] = (0.05, 0.0, 0.0)
    with pytest.raises(UnreachableError, match="inner workspace"):
        arm.ik(pose)


def test_joint_limit_is_reported_with_joint_name():
    robot = load_robot("puma560")
    q = np.radians([10, 40, -60, 20, 30, 40])
    pose = robot.fk(q)
    # axis 4 turn +1 puts J4 at 380° > 170°
    with pytest.raises(UnreachableError, match=r"J4 at 380\.0° outside"):
        robot.ik(pose, robot.config_of(q) + " T1:1")


def test_damped_least_squares_for_a_non_spherical_wrist():
    spec = load_spec("puma560")
    joints = list(spec.joints)
    joints[4] = dataclasses.replace(joints[4], a=0.02)  # offset wrist: no closed form
    robot = Robot(dataclasses.replace(spec, joints=tuple(joints)))
    assert robot.kinematic_class == "general"
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(robot.q_min, robot.q_max) * 0.6
        q2 = robot.ik(robot.fk(q), seed=q + rng.normal(0, 0.05, 6))
        np.testing.assert_allclose(robot.fk(q2), robot.fk(q), atol=1e-9)
    far = np.eye(4)
    far[:3, 3] = (3.0, 0, 0)
    with pytest.raises(UnreachableError, match="did not converge"):
        robot.ik(far, seed=np.zeros(6))
