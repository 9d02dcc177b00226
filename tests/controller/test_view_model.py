"""The arm as geometry: URDF round trip through Pinocchio's URDF parser, ROS's check_urdf, and the
3-D view's link frames against the robot's forward kinematics and an independent DH product."""

from __future__ import annotations

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from vrc.controller.model import builtin_names, load_robot
from vrc.controller.model.urdf import robot_urdf
from vrc.controller.model.visual import ShapeKind, visual_model

ROBOTS = builtin_names()
TOL = 1e-9


def _random_poses(robot, count: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.q_min, robot.q_max, size=(count, robot.dof))


def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """The seed's standard DH matrix A_i = Rz(θ) Tz(d) Tx(a) Rx(α), written out."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def _dh_link_frames(robot, q: np.ndarray) -> list[np.ndarray]:
    """Link i's frame = A_1 … A_{i−1} · Rz(q_i + offset_i) (joint i on z_{i−1})."""
    out, t = [np.eye(4)], np.eye(4)
    for qi, j in zip(q, robot.spec.joints, strict=True):
        out.append(t @ _dh(qi + j.offset, 0.0, 0.0, 0.0))
        t = t @ _dh(qi + j.offset, j.d, j.a, j.alpha)
    out.append(t)  # the flange, DH frame n
    return out


@pytest.mark.parametrize("name", ROBOTS)
def test_urdf_round_trip_through_pinocchio(name):
    robot = load_robot(name)
    text = robot_urdf(robot)
    model = pin.buildModelFromXML(text)
    model.gravity = pin.Motion(np.array(robot.spec.gravity), np.zeros(3))
    data = model.createData()
    assert model.nq == robot.dof
    assert list(model.names)[1:] == list(robot.joint_names)
    np.testing.assert_allclose(model.lowerPositionLimit, robot.q_min, atol=1e-12)
    np.testing.assert_allclose(model.upperPositionLimit, robot.q_max, atol=1e-12)
    np.testing.assert_allclose(model.velocityLimit, robot.qd_max, atol=1e-12)
    np.testing.assert_allclose(model.effortLimit, robot.tau_peak, rtol=1e-12)
    tool, flange = model.getFrameId("tool"), model.getFrameId("flange")
    rng = np.random.default_rng(3)
    for q in _random_poses(robot, 200):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        assert np.abs(data.oMf[tool].homogeneous - robot.fk(q)).max() < TOL
        assert np.abs(data.oMf[flange].homogeneous - robot.flange(q)).max() < TOL
        ref = _dh_link_frames(robot, q)
        for i in range(1, robot.dof + 1):
            assert np.abs(data.oMi[i].homogeneous - ref[i]).max() < TOL
        qd, qdd = rng.normal(size=robot.dof), rng.normal(size=robot.dof)
        # inertial parameters: the rigid-body dynamics agree too (armature is not URDF)
        tau = pin.rnea(model, data, q, qd, qdd)
        np.testing.assert_allclose(tau, robot.rnea(q, qd, qdd), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", ROBOTS)
def test_urdf_is_well_formed_and_carries_visuals(name):
    robot = load_robot(name)
    root = ET.fromstring(robot_urdf(robot))
    links = {e.get("name") for e in root.iter("link")}
    assert {"base_link", "flange", "tool", *(f"link{i}" for i in range(1, robot.dof + 1))} \
        <= links
    joints = [e for e in root.iter("joint") if e.get("type") == "revolute"]
    assert [j.get("name") for j in joints] == list(robot.joint_names)
    shapes = sum(len(link.shapes) for link in visual_model(robot).links)
    assert len(list(root.iter("visual"))) == shapes
    masses = [float(e.get("value")) for e in root.iter("mass")]
    np.testing.assert_allclose(masses, [j.mass for j in robot.spec.joints])


@pytest.mark.skipif(shutil.which("check_urdf") is None,
                    reason="ROS urdfdom's check_urdf is not installed (apt-get install "
                           "liburdfdom-tools)")
@pytest.mark.parametrize("name", ROBOTS)
def test_ros_urdfdom_parses_the_export(name, tmp_path):
    path = tmp_path / f"{name}.urdf"
    done = subprocess.run([sys.executable, "-m", "vrc.controller.cli", "robots", "export-urdf",
                           name, "-o", str(path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    out = subprocess.run(["check_urdf", str(path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "Successfully Parsed XML" in out.stdout
    chain = [line.split(":")[-1].strip() for line in out.stdout.splitlines()
             if line.strip().startswith("child(")]
    assert chain == [*(f"link{i}" for i in range(1, load_robot(name).dof + 1)), "flange", "tool"]


def test_export_urdf_bad_name_is_a_usage_error():
    done = subprocess.run([sys.executable, "-m", "vrc.controller.cli", "robots", "export-urdf",
                           "nosuch"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "unknown robot 'nosuch'" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("name", ROBOTS)
def test_visual_model_follows_the_dh_table(name):
    robot = load_robot(name)
    vm = visual_model(robot)
    assert [link.index for link in vm.links] == list(range(robot.dof + 1))
    for joint, link in zip(robot.spec.joints, vm.links[1:], strict=True):
        # the centre lines of link i run from its joint along d then a to DH frame i
        assert link.radius > 0
        ends = [p1 for _p0, p1 in link.segments]
        if abs(joint.a) > 0 or abs(joint.d) > 0:
            assert any(np.allclose(e, [joint.a, 0.0, joint.d]) for e in ends)
        for s in link.shapes:
            assert s.kind in ShapeKind
            assert np.allclose(s.pose[:3, :3].T @ s.pose[:3, :3], np.eye(3))


viser = pytest.importorskip("viser")


@pytest.fixture(scope="module")
def server():
    from vrc.controller.view.live import open_server

    srv = open_server(0, "test")
    yield srv
    srv.stop()


def _pose(handle) -> np.ndarray:
    w, x, y, z = (float(v) for v in handle.wxyz)
    t = np.eye(4)
    t[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
    t[:3, 3] = np.asarray(handle.position, dtype=float)
    return t


@pytest.mark.parametrize("name", ROBOTS)
def test_view_link_frames_equal_fk(server, name):
    from vrc.controller.view.scene import ArmScene

    robot = load_robot(name)
    scene = ArmScene(server, robot)
    flange_in_last = None
    for q in _random_poses(robot, 100, seed=11):
        tcp = scene.show(q)
        ref = _dh_link_frames(robot, q)
        poses = [_pose(h) for h in scene.links]  # what the page was sent
        for i in range(robot.dof + 1):
            assert np.abs(poses[i] - ref[i]).max() < TOL, (name, i)
        if flange_in_last is None:
            j = robot.spec.joints[-1]
            flange_in_last = _dh(0.0, j.d, j.a, j.alpha)
        assert np.abs(poses[-1] @ flange_in_last - robot.flange(q)).max() < TOL
        assert np.abs(_pose(scene.tool) - robot.fk(q)).max() < TOL
        assert np.abs(tcp - robot.fk(q)).max() < TOL


def _robot_with_mesh(tmp_path, mesh_name: str = "meshes/forearm.stl"):
    """planar2r's file with a mesh on link 2: a 0.4 × 0.06 × 0.06 m box made here."""
    import trimesh
    from vrc.controller.model import BUILTIN_DIR

    (tmp_path / "meshes").mkdir(exist_ok=True)
    box = trimesh.creation.box(extents=(0.4, 0.06, 0.06))
    box.apply_translation((-0.2, 0.0, 0.0))  # in DH frame 2: from joint 2's axis to the tip
    box.export(tmp_path / "meshes" / "forearm.stl")
    text = (BUILTIN_DIR / "planar2r.toml").read_text()
    head, sep, tail = text.partition("[[joint]]")
    second = tail.split("[[joint]]")
    second[1] = second[1].replace("  [joint.link]\n",
                                  f'  [joint.link]\n  mesh = "{mesh_name}"\n', 1)
    path = tmp_path / "meshy.toml"
    path.write_text(head + sep + "[[joint]]".join(second))
    return path


def test_a_mesh_named_by_the_robot_file_is_drawn_and_exported(tmp_path, server):
    from vrc.controller.view.scene import ArmScene

    robot = load_robot(str(_robot_with_mesh(tmp_path)))
    link2 = visual_model(robot).links[2]
    meshes = [s for s in link2.shapes if s.kind is ShapeKind.MESH]
    assert len(meshes) == 1 and meshes[0].mesh == str(tmp_path / "meshes" / "forearm.stl")
    # placed in DH frame 2 (like the inertial data): at the end of the link's a
    np.testing.assert_allclose(meshes[0].pose[:3, 3], [robot.spec.joints[1].a, 0.0, 0.0])
    root = ET.fromstring(robot_urdf(robot))
    assert [m.get("filename") for m in root.iter("mesh")] == [(tmp_path / "meshes" /
                                                               "forearm.stl").as_uri()]
    model = pin.buildModelFromXML(robot_urdf(robot))
    q = np.array([0.3, -0.7])
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    assert np.abs(data.oMf[model.getFrameId("tool")].homogeneous - robot.fk(q)).max() < TOL
    scene = ArmScene(server, robot)
    np.testing.assert_allclose(scene.show(q), robot.fk(q), atol=TOL)


def test_a_missing_mesh_names_the_field(tmp_path):
    from vrc.controller.errors import RobotFileError

    path = _robot_with_mesh(tmp_path, "meshes/nosuch.stl")
    with pytest.raises(RobotFileError, match=r"joint\[2\]\.link.*mesh.*file not found.*nosuch"):
        load_robot(str(path))
