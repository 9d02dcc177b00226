"""The live view and the replay view without a browser: what the page is sent (node poses, the
status panel, the frames) for a given controller state or trace row; the served pendant.

The live page is drawn by :class:`controller.view.server.ViewServer` (in the view process in a
run); here it runs in the test's process, fed the snapshots as they cross the pipe
(through :mod:`controller.view.shared`)."""

from __future__ import annotations

import io
import re
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from vrc.controller.model import load_robot
from vrc.controller.model.euler import pose_from_pdl

pytest.importorskip("viser")

from vrc.controller.view import wire
from vrc.controller.view.live import ArmSnapshot, path_joints, snapshot_of
from vrc.controller.view.server import ViewServer, _Outlet


def _pose(handle) -> np.ndarray:
    w, x, y, z = (float(v) for v in handle.wxyz)
    t = np.eye(4)
    t[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
    t[:3, 3] = np.asarray(handle.position, dtype=float)
    return t


def _through_shared(snap: ArmSnapshot, path=None) -> ArmSnapshot:
    """``snap`` as the view process reads it from the shared state block."""
    import os

    from vrc.controller.view.shared import SharedState

    writer = SharedState.create()
    reader = SharedState.open(os.dup(writer.fd))
    try:
        writer.publish(snap, path)
        return reader.read()
    finally:
        reader.close()
        writer.close()


def _view_server(robot: str = "puma560") -> ViewServer:
    import io

    return ViewServer(wire.Start(robot, 0, "test"), _Outlet(io.BytesIO()))


@pytest.fixture
def view():
    v = _view_server()
    yield v
    v.close()


def test_render_sends_the_measured_arm_frames_and_status(view):
    robot = view.robot
    q = np.radians([10.0, 30.0, -120.0, 5.0, -60.0, 20.0])
    q_ref = q + np.radians([0.5, -0.25, 0.0, 0.0, 0.0, 0.0])
    base = pose_from_pdl(100.0, -50.0, 0.0, 90.0, 0.0, 0.0)
    uframe = pose_from_pdl(600.0, 0.0, 200.0, 0.0, 0.0, 0.0)
    tool = pose_from_pdl(0.0, 0.0, 120.0, 0.0, 0.0, 0.0)
    snap = ArmSnapshot(t=1.25, q=q, q_ref=q_ref, state="RUNNING", program="pack", line=9,
                       override=40.0, bus_load=0.495, base=base, uframe=uframe, tool=tool,
                       outputs={"$DOUT[1]": True})
    view.render(_through_shared(snap))  # as the view process reads it
    scene = view.scene
    assert np.abs(_pose(scene.base) - base).max() < 1e-9
    assert np.abs(_pose(scene.uframe) - uframe).max() < 1e-9
    # $TOOL is the PDL2 TCP: flange · $TOOL (the robot file's own tool is not applied twice)
    assert np.abs(_pose(scene.tool) - robot.flange(q) @ tool).max() < 1e-9
    assert np.abs(_pose(scene.links[-1]) - scene.kin.link_frames(q)[-1]).max() < 1e-12
    text = view.status.content
    assert "**RUNNING**" in text and "**pack**" in text and "line **9**" in text
    assert "ovr 40 %" in text and "bus load 49.5 %" in text and "`$DOUT[1]=1`" in text
    rows = dict(re.findall(r"^\| (J\d) \| (-?\d+\.\d\d) \|", text, flags=re.M))
    assert rows == {f"J{i + 1}": f"{v:.2f}" for i, v in enumerate(np.degrees(q))}
    # following error = reference − measured, in degrees
    assert re.search(r"^\| J1 \| 10\.00 \| \+0\.500 \|$", text, flags=re.M)
    assert re.search(r"^\| J2 \| 30\.00 \| -0\.250 \|$", text, flags=re.M)


def test_snapshot_of_a_unit_carries_its_plan_and_frames():
    from vrc.controller.unit import ControlUnit, RunOptions

    unit = ControlUnit(RunOptions(), write=lambda _t: None)
    try:
        unit.ensure_runtime()
        unit.drives_on()
        from vrc.interpreter.values import Position

        unit.runtime.sysvars["$UFRAME"] = Position(500.0, 0.0, 100.0, 0.0, 0.0, 0.0, "")
        snap = snapshot_of(unit)
        assert (snap.state == "READY" and snap.plan == () and snap.bus_load is None) or \
            snap.bus_load >= 0
        np.testing.assert_allclose(snap.q, unit.q)
        np.testing.assert_allclose(snap.uframe, pose_from_pdl(500.0, 0.0, 100.0, 0, 0, 0))
        # a queued move shows up as a planned path from where the arm is to the target
        from vrc.controller.motion import Termination
        from vrc.planner.joint import plan_ptp

        target = unit.q + np.radians([20.0, 0, 0, 0, 0, 0])
        unit.queue.submit(plan_ptp(unit.robot, unit.q, target), None, Termination())
        snap = snapshot_of(unit)
        assert len(snap.plan) == 1
        view = _view_server()
        try:
            points = view.path_points(_through_shared(snap, path_joints(snap.plan)).path_q)
            np.testing.assert_allclose(points[0], unit.robot.fk(unit.q)[:3, 3], atol=1e-9)
            np.testing.assert_allclose(points[-1], unit.robot.fk(target)[:3, 3], atol=1e-9)
        finally:
            view.close()
    finally:
        unit.close()


def test_replay_view_shows_trace_rows_and_jumps_to_a_line(tmp_path):
    from vrc.controller.view.replay import ReplayView

    robot = load_robot("puma560")
    n = 50
    t = np.arange(n) * 0.004
    q = robot.home + np.outer(np.linspace(0, 1, n), np.radians([30, -10, 5, 0, 20, 0]))
    tcp = np.array([robot.fk(x)[:3, 3] for x in q])
    trace = {"t": t, "x": tcp[:, 0], "y": tcp[:, 1], "z": tcp[:, 2],
             "line": np.where(np.arange(n) < 20, 5.0, 7.0)}
    for i in range(6):
        trace[f"q{i + 1}"] = q[:, i]
        trace[f"qd{i + 1}"] = q[:, i] + 0.001
    view = ReplayView(robot, trace, 0, "replay")
    try:
        k = view.show_at(0.1)
        assert k == 25
        frames = view.scene.kin.link_frames(q[25])
        assert np.abs(_pose(view.scene.links[-1]) - frames[-1]).max() < 1e-9
        assert np.abs(_pose(view.scene.tool) - robot.fk(q[25])).max() < 1e-9
        assert "line **7**" in view.status.content
        view.jump.value = "7"
        view._jump()
        assert view.shown_row == 20 and float(view.slider.value) == pytest.approx(t[20])
    finally:
        view.close()


def test_served_pendant_takes_terminal_lines_and_announces_the_page():
    done = subprocess.run([sys.executable, "-m", "vrc.controller.cli", "pendant", "--view", "0"],
                          input="jog J2 -\nstatus\nquit\n", capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert re.search(r"view: http://127\.0\.0\.1:\d+/", done.stderr)
    assert "vrc> jog J2 -" in done.stdout
    status = [line for line in done.stdout.splitlines() if line.startswith("drives ON")]
    joints = [float(v) for v in status[-1].split("| J")[1].split("|")[0].split()]
    # a jog ends within JNT_COARSE (0.1°) of its target: J2 from 45° by the 5° step
    np.testing.assert_allclose(joints, [0.0, 40.0, -135.0, 0.0, -90.0, 0.0], atol=0.11)
    assert "(viser)" not in done.stdout and "Websocket" not in done.stdout


def test_work_cell_solids_are_drawn_where_the_cell_says(view):
    """Stand-in records with the work-cell module's field names (the module is another part)."""
    from types import SimpleNamespace as NS

    kind = lambda v: NS(value=v)  # noqa: E731
    rot = pose_from_pdl(0, 0, 0, 30.0, 0.0, 0.0)[:3, :3]
    cell = NS(obstacles=[
        NS(name="ball", kind=kind("sphere"), center=np.array([0.7, -0.15, 0.7]), radius=0.04),
        NS(name="crate", kind=kind("box"), center=np.array([0.5, 0.4, 0.1]), rotation=rot,
           half=np.array([0.1, 0.2, 0.1])),
        NS(name="post", kind=kind("capsule"), a=np.array([0.3, -0.5, 0.0]),
           b=np.array([0.3, -0.5, 0.6]), radius=0.05)],
        surfaces=[NS(name="table", kind=kind("plane"), point=np.array([0.5, 0.0, 0.2]),
                     normal=np.array([0.0, 0.0, 1.0]))])
    nodes = view.scene.show_cell(cell)
    assert set(nodes) == {"ball", "crate", "post", "table"}
    ball = nodes["ball"]
    np.testing.assert_allclose(ball.position, [0.7, -0.15, 0.7])
    crate = _pose(nodes["crate"])
    np.testing.assert_allclose(crate[:3, :3], rot, atol=1e-12)
    post = _pose(nodes["post"])
    np.testing.assert_allclose(post[:3, 3], [0.3, -0.5, 0.3])
    np.testing.assert_allclose(post[:3, 2], [0.0, 0.0, 1.0], atol=1e-12)
    table = _pose(nodes["table"])
    np.testing.assert_allclose(table[:3, 2], [0.0, 0.0, 1.0], atol=1e-12)


def test_a_joint_motion_below_the_display_step_is_not_drawn(view):
    from vrc.controller.view.live import Q_DISPLAY_STEP

    scene = view.scene
    q = np.radians([10.0, 30.0, -120.0, 5.0, -60.0, 20.0])
    scene.show(q)
    drawn = [_pose(h) for h in scene.links]
    scene.show(q + 0.5 * Q_DISPLAY_STEP)  # invisible: nothing is sent, the arm stays drawn at q
    assert all(np.array_equal(_pose(h), t) for h, t in zip(scene.links, drawn, strict=True))
    q2 = q + 2.0 * Q_DISPLAY_STEP
    scene.show(q2)
    for h, t in zip(scene.links, scene.kin.link_frames(q2), strict=True):
        assert np.abs(_pose(h) - t).max() < 1e-12


def test_the_page_paces_its_frames_at_the_display_rate():
    from html.parser import HTMLParser

    from vrc.controller.view.pacing import MAX_FPS, MIN_FPS, pacing_html

    class Frames(HTMLParser):
        def __init__(self):
            super().__init__()
            self.docs = []

        def handle_starttag(self, tag, attrs):
            if tag == "iframe":
                self.docs.append(dict(attrs)["srcdoc"])  # unescaped by the parser

    def script(fps: float, text: str | None = None) -> str:
        parser = Frames()
        parser.feed(pacing_html(fps) if text is None else text)
        (doc,) = parser.docs
        assert doc.startswith("<script>") and doc.endswith("</script>")
        return doc

    assert "asked = 12.5, soft = 12.5;" in script(12.5)
    # under a software renderer at most the lower rate; never above the one asked for
    assert "asked = 10.0, soft = 5.0;" in script(0.0, pacing_html(10.0, 5.0))
    assert "asked = 4.0, soft = 5.0;" in script(0.0, pacing_html(4.0, 5.0))
    assert f"asked = {MAX_FPS!r}," in script(1000.0)  # clamped
    assert f"asked = {MIN_FPS!r}," in script(0.0)
    # the view process puts it on every page, at the display rate it was started with
    v = ViewServer(wire.Start("puma560", 0, "test", rate_hz=7.0), _Outlet(io.BytesIO()))
    try:
        assert "asked = 7.0, soft = 7.0;" in script(0.0, v.pacing.content)
    finally:
        v.close()
