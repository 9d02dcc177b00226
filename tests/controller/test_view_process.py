"""The live view across its process boundary: the simulation's side (:class:`LiveView`) and the
view process (`python -m vrc.controller.view.server`).

- nothing is sampled or sent while no tab is connected, and snapshots flow once one is (a
  websocket client speaking viser's subprotocol, with viser's own message records, stands in for
  the browser);
- only what the page would show differently is sent: a still arm, or one that moved less than
  the display step, is sampled but not sent;
- a work cell crosses the pipe and is drawn;
- a dead view process is reported on stderr and the feeding stops; the caller goes on.

Bounded by time-outs; they assert behaviour, never timing.
"""

from __future__ import annotations

import contextlib
import pickle
import threading
import urllib.request

import numpy as np
import pytest
from vrc.controller.model import load_robot

viser = pytest.importorskip("viser")

from vrc.controller.view import live, wire  # noqa: E402
from vrc.controller.view.live import ArmSnapshot, LiveView  # noqa: E402
from vrc.controller.view.shared import SharedState  # noqa: E402

TIMEOUT_S = 60.0


def _until(condition, what: str) -> None:
    """Wait (bounded) until ``condition()`` holds, polling on an Event's clock."""
    tick = threading.Event()
    for _ in range(int(TIMEOUT_S / 0.02)):
        if condition():
            return
        tick.wait(0.02)
    raise AssertionError(f"timed out waiting for {what}")


class _Source:
    """A snapshot source that counts its calls; ``step`` [rad] moves every joint per call."""

    def __init__(self, robot, step: float = 0.0):
        self.calls = 0
        self.q = robot.home.copy()
        self.step = step
        self.line = 3

    def __call__(self) -> ArmSnapshot:
        self.calls += 1
        self.q = self.q + self.step
        return ArmSnapshot(t=0.01 * self.calls, q=self.q, q_ref=self.q, state="RUNNING",
                           program="probe", line=self.line)


@contextlib.contextmanager
def _tab(view):
    """A websocket client that viser counts as a connected tab, for the duration."""
    import msgspec
    from viser import _messages as vm
    from websockets.sync.client import connect

    ws = connect(view.url.replace("http", "ws"), open_timeout=TIMEOUT_S,
                 subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
    try:
        # viser counts a client once its first camera message arrives, as a page sends it
        ws.send(msgspec.msgpack.encode(vm.ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(2.0, -2.0, 1.5), fov=1.0, near=0.01,
            far=100.0, image_height=480, image_width=640, look_at=(0.0, 0.0, 0.5),
            up_direction=(0.0, 0.0, 1.0)).as_serializable_dict()))
        _until(lambda: view.clients == 1, "the view process to count the tab")
        yield ws
    finally:
        ws.close()


@pytest.fixture
def robot():
    return load_robot("puma560")


def test_snapshots_flow_only_while_a_tab_is_connected(robot):
    view = LiveView(robot, 0, "probe")
    try:
        source = _Source(robot, step=0.01)  # a moving arm
        view.attach(source)
        # the page is served by the other process …
        with urllib.request.urlopen(view.url, timeout=TIMEOUT_S) as reply:
            assert reply.status == 200 and b"<html" in reply.read().lower()
        # … and with no tab connected nothing was sampled or sent
        assert source.calls == 0 and view.frames == 0 and view.clients == 0
        with _tab(view):
            _until(lambda: view.frames >= 3, "snapshots to be sent")
            assert source.calls >= view.frames
        _until(lambda: view.clients == 0, "the view process to see the tab go")
        assert view.alive
    finally:
        view.close()


def test_only_what_the_page_would_show_differently_is_sent(robot, monkeypatch):
    monkeypatch.setattr(live, "STILL_PERIOD_S", 1e9)  # no clock refresh while still
    view = LiveView(robot, 0, "probe")
    try:
        source = _Source(robot)  # standing still
        view.attach(source)
        with _tab(view):
            _until(lambda: view.frames == 1, "the first snapshot")

            def sampled_more() -> None:
                calls = source.calls
                _until(lambda: source.calls >= calls + 5, "more samples")

            sampled_more()
            assert view.frames == 1  # sampled, not sent
            source.q = source.q + 0.5 * live.Q_DISPLAY_STEP  # less than the display step
            sampled_more()
            assert view.frames == 1
            source.q = source.q + 2.0 * live.Q_DISPLAY_STEP
            _until(lambda: view.frames == 2, "the visible motion to be sent")
            source.line = 4  # the program moved on: the panel changes
            _until(lambda: view.frames == 3, "the new line to be sent")
            sampled_more()
            assert view.frames == 3
            np.testing.assert_array_equal(view.last.q, source.q)
    finally:
        view.close()


def test_a_snapshot_crosses_shared_memory_unchanged():
    import os

    base = np.arange(16, dtype=float).reshape(4, 4)
    q = np.array([0.1, -0.2, 0.3])
    snap = ArmSnapshot(t=2.0, q=q, q_ref=q + 0.01, state="HELD", program="p", line=7,
                       base=base, plan=(object(),), plan_key=(1,), outputs={"$DOUT[2]": True},
                       bus_load=0.25, override=30.0, fault="f", note="n")
    path = np.arange(15, dtype=float).reshape(5, 3)
    writer = SharedState.create()
    reader = SharedState.open(os.dup(writer.fd))  # as the view process maps it
    try:
        assert reader.read() is None  # nothing published yet
        writer.publish(snap, path)
        back = reader.read()
        assert reader.read() is None  # nothing new since
        assert back.plan == () and back.plan_key == (1,)
        np.testing.assert_array_equal(back.path_q, path)
        np.testing.assert_array_equal(back.q, q)
        np.testing.assert_array_equal(back.q_ref, q + 0.01)
        np.testing.assert_array_equal(back.base, base)
        assert back.uframe is None and back.tool is None
        assert (back.t, back.state, back.program, back.line, back.outputs, back.bus_load,
                back.override, back.fault, back.note) == \
            (2.0, "HELD", "p", 7, {"$DOUT[2]": True}, 0.25, 30.0, "f", "n")
        # the same plan again: its samples stay with it; a new plan without samples has none
        writer.publish(ArmSnapshot(t=2.5, q=q + 1, plan_key=(1,)))
        again = reader.read()
        np.testing.assert_array_equal(again.path_q, path)
        assert again.q_ref is None and again.bus_load is None and again.state == ""
        writer.publish(ArmSnapshot(t=3.0, q=q, plan_key=(2,)))
        assert reader.read().path_q is None
    finally:
        reader.close()
        writer.close()


def test_a_work_cell_crosses_the_pipe_and_is_drawn(robot, tmp_path):
    cell_module = pytest.importorskip("vrc.controller.cell")
    from tests.integration.conftest import PROGRAMS

    cell = cell_module.load_cell(PROGRAMS / "transfer.cell.toml")
    msg = pickle.loads(pickle.dumps(wire.ShowCell(cell)))  # what the view process receives
    import io

    from vrc.controller.view.server import ViewServer, _Outlet

    server = ViewServer(wire.Start("puma560", 0, "cell"), _Outlet(io.BytesIO()))
    try:
        nodes = server.scene.show_cell(msg.cell)
        names = {o.name for o in cell.obstacles} | {s.name for s in cell.surfaces}
        assert set(nodes) == names and names
    finally:
        server.close()


def test_a_dead_view_process_is_reported_and_the_caller_goes_on(robot, capfd):
    view = LiveView(robot, 0, "probe")
    try:
        view.attach(_Source(robot))
        view._proc.kill()
        _until(lambda: not view.alive, "the feed to notice")
        view.show("status", "ok")  # the pendant's console: dropped, no error
        view._watched.set()  # even as if a tab were connected: nothing is published
        assert not view.offer(_Source(robot))
    finally:
        view.close()
    err = capfd.readouterr().err
    assert "view: the view process has ended" in err and "the run goes on" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("name", ["puma560", "fivebar"])
def test_the_view_process_loads_the_same_robot_file(name, tmp_path):
    """A robot from a user's file (not a built-in name) is found again by the view process."""
    import shutil

    from vrc.controller.model import BUILTIN_DIR
    from vrc.controller.view.live import robot_source

    own = tmp_path / f"my_{name}.toml"
    shutil.copy(BUILTIN_DIR / f"{name}.toml", own)
    robot = load_robot(str(own))
    source = robot_source(robot)
    assert source == str(own.resolve())
    again = load_robot(source)
    assert type(again) is type(robot) and again.dof == robot.dof
    q = np.asarray(robot.home, dtype=float)
    np.testing.assert_allclose(again.fk(q), robot.fk(q), atol=1e-12)


_WRITER = """
import sys
import numpy as np
from vrc.controller.view.live import ArmSnapshot
from vrc.controller.view.shared import SharedState

block = SharedState.open(int(sys.argv[1]))
for k in range(1, int(sys.argv[2])):
    q = np.full(6, float(k))
    block.publish(ArmSnapshot(t=float(k), q=q, q_ref=q + 0.5, line=k // 7, program=f"p{k // 7}",
                              plan_key=(k // 7,)))
"""


def test_a_torn_record_is_never_read():
    """A writer process (true parallelism) publishes as fast as it can records whose fields
    all follow from one counter k; every record read meanwhile must be one whole record."""
    import os
    import subprocess
    import sys

    from vrc.controller.view.shared import TornRead

    block = SharedState.create()
    reader = SharedState.open(os.dup(block.fd))
    writer = subprocess.Popen([sys.executable, "-c", _WRITER, str(block.fd), "100000"],
                              pass_fds=(block.fd,))
    whole = refused = 0
    try:
        while writer.poll() is None and whole < 20000:
            try:
                snap = reader.read(fresh_only=False)
            except TornRead:
                refused += 1
                continue
            if snap is None:
                continue
            k = snap.t
            assert np.array_equal(snap.q, np.full(6, k)), snap
            assert np.array_equal(snap.q_ref, np.full(6, k + 0.5)), snap
            assert (snap.line, snap.program, snap.plan_key) == \
                (int(k) // 7, f"p{int(k) // 7}", (int(k) // 7,)), snap
            whole += 1
        assert whole > 100, (whole, refused)  # it read while the writer wrote
    finally:
        writer.kill()
        writer.wait(timeout=TIMEOUT_S)
        reader.close()
        block.close()


def test_a_corrupt_record_is_refused():
    """A copy whose bytes do not match the CRC the writer stored (as a copy torn by reordered
    loads would be) is never returned."""
    import os

    from vrc.controller.view import shared

    block = SharedState.create()
    reader = SharedState.open(os.dup(block.fd))
    try:
        q = np.array([0.1, 0.2, 0.3])
        block.publish(ArmSnapshot(t=1.0, q=q, q_ref=q))
        block._buf[shared._STATE_AT + 16 + shared._HEAD.size] ^= 0xFF  # a byte of q[0]
        with pytest.raises(shared.TornRead):
            reader.read()
        block.publish(ArmSnapshot(t=2.0, q=q, q_ref=q))
        np.testing.assert_array_equal(reader.read().q, q)
    finally:
        reader.close()
        block.close()


def test_the_page_shows_what_the_control_loop_published():
    """`vrc run --view` as the command builds and runs it, with a tab connected: the control
    loop publishes the unit's state (the run's progress callback); after the run the view's own
    thread publishes the final state, which is the unit's own, and which the view process's
    drawing turns into the unit's link frames and joint table."""
    import argparse
    import io
    import os
    import re

    from vrc.controller.commands import run as run_command
    from vrc.controller.view.live import robot_source
    from vrc.controller.view.server import ViewServer, _Outlet

    from tests.integration.conftest import PROGRAMS

    parser = argparse.ArgumentParser()
    run_command.configure(parser)
    args = parser.parse_args([str(PROGRAMS / "pack.pdl"), "--cycles", "1", "--view", "0"])
    unit, view, *_ = run_command._build(args)
    reader = None
    try:
        blocks = unit.max_block_cycles
        with _tab(view):
            publisher = view.publisher(None, unit)
            unit.run(publisher)
            assert publisher.published >= 1  # written by the control loop itself
            assert unit.max_block_cycles == blocks  # the view leaves the unit's blocks alone
            _until(lambda: view.last is not None and view.last.t == unit.time,
                   "the final state to be published")
            reader = SharedState.open(os.dup(view.shared.fd))  # as the view process maps it
            snap = reader.read()
        assert snap.t == unit.time and snap.state == unit.state.value
        np.testing.assert_array_equal(snap.q, unit.q)
        np.testing.assert_array_equal(snap.q_ref, unit.q_ref)
        assert snap.program == unit.program_name == "pack"
        page = ViewServer(wire.Start(robot_source(unit.robot), 0, "t"), _Outlet(io.BytesIO()))
        try:
            page.render(snap, (snap.plan_key, snap.path_q))
            frames = page.scene.kin.link_frames(unit.q)
            for handle, t in zip(page.scene.links, frames, strict=True):
                np.testing.assert_allclose(handle.position, t[:3, 3], atol=1e-12)
            rows = dict(re.findall(r"^\| (J\d) \| (-?\d+\.\d\d) \|", page.status.content,
                                   flags=re.M))
            assert rows == {f"J{i + 1}": f"{v:.2f}" for i, v in enumerate(np.degrees(unit.q))}
        finally:
            page.close()
    finally:
        if reader is not None:
            reader.close()
        view.close()
        unit.close()
