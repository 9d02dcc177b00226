"""The view process: ``python -m vrc.controller.view.server``, started by
:class:`controller.view.live.LiveView`.

It loads the robot model itself, serves the viser page, and while a tab is connected samples the
arm's state that the simulation publishes in shared memory (:mod:`controller.view.shared`) at
the display rate (≤ 30 Hz) and draws what is new: link frames by its own forward kinematics,
the planned path from its joint samples, the TCP trace, the status panel. Work cells and pendant
console lines come over standard input (:mod:`controller.view.wire`). With a web pendant its buttons
send command lines back on standard output, for the simulation's pendant loop. It tells the
simulation how many tabs are connected (none: the simulation sends nothing). It ends, quietly,
when its standard input closes.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
from vrc.controller.view import live, wire
from vrc.controller.view.live import ArmSnapshot, status_markdown
from vrc.controller.view.pacing import pacing_html
from vrc.controller.view.scene import ArmScene
from vrc.controller.view.shared import TornRead

__all__ = ["ViewServer", "main"]

MAX_DUTY = 0.5  # share of one core the drawing thread may use before the display rate drops
# status panel updates per second (the arm itself at the display rate): numbers for reading; each
# update costs the page's scripts about 8 ms under software WebGL (measured: the renderer's
# script time 0.10 → 0.06 s/s with the panel still, at 5 Hz)
STATUS_RATE_HZ = 2.0
NICENESS = 5  # the view process's scheduling niceness (added to the simulation's)


class _Outlet:
    """Messages to the simulation (standard output), from any thread."""

    def __init__(self, stream):
        self._stream = stream
        self._lock = threading.Lock()
        self.open = True

    def send(self, message: object) -> None:
        with self._lock:
            if not self.open:
                return
            try:
                wire.write_message(self._stream, message)
            except (OSError, ValueError):  # the simulation has gone: we end with our stdin
                self.open = False

    def put(self, line: str, _origin=None) -> None:
        """The :class:`~controller.view.web_pendant.CommandQueue` interface of the web pendant."""
        self.send(wire.PendantLine(line))


class ViewServer:
    """The page of one run: scene, status panel, optional web pendant.

    Args:
        start: the :class:`~controller.view.wire.Start` record.
        outlet: where client counts and pendant lines go.
    """

    def __init__(self, start: wire.Start, outlet: _Outlet):
        from vrc.controller.model import load_robot

        self.robot = load_robot(start.robot)
        self.outlet = outlet
        self.server = live.open_server(start.port, start.title)
        self.scene = ArmScene(self.server, self.robot)
        self.status = self.server.gui.add_markdown("*waiting for the controller*")
        self._status_text = ""
        self._status_key: tuple = ()
        self._status_at = -1e9
        self.web = None
        if start.pendant is not None:
            from vrc.controller.view.web_pendant import WebPendant

            self.web = WebPendant(self.server, self.robot.dof, outlet, start.pendant.joint_step,
                                  start.pendant.inputs)
        self.period = 1.0 / min(float(start.rate_hz), live.MAX_RATE_HZ)
        # the browser draws at most at the display rate too (see controller.view.pacing)
        self.pacing = self.server.gui.add_html(pacing_html(1.0 / self.period,
                                                           start.software_rate_hz))
        self._lock = threading.Lock()
        self._fresh = threading.Event()  # a new tab: draw the newest state at once
        self._stop = threading.Event()
        self.shared = None
        if start.shared_fd is not None:
            from vrc.controller.view.shared import SharedState

            self.shared = SharedState.open(start.shared_fd)
        self._clients = 0
        self._warned = False
        self.server.on_client_connect(lambda _c: self._count(+1))
        self.server.on_client_disconnect(lambda _c: self._count(-1))

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def _count(self, step: int) -> None:
        with self._lock:
            self._clients = max(0, self._clients + step)
            n = self._clients
        self.outlet.send(wire.Clients(n))
        if step > 0:
            self._fresh.set()  # a new tab gets the newest state at once

    # -- input ------------------------------------------------------------------------------
    def feed(self, stream) -> None:
        """Read messages until the end of ``stream`` (the simulation's pipe), then stop."""
        while True:
            msg = wire.read_message(stream)
            if msg is None:
                break
            if isinstance(msg, wire.ShowCell):
                self.scene.show_cell(msg.cell)
            elif isinstance(msg, wire.PendantLog) and self.web is not None:
                self.web.show(msg.line, msg.reply)
        self._stop.set()
        self._fresh.set()

    def sample(self) -> ArmSnapshot | None:
        """The state the simulation published since the last sample (None: nothing new, or
        no consistent copy this time)."""
        if self.shared is None:
            return None
        try:
            return self.shared.read()
        except (TornRead, ValueError, EOFError, pickle.UnpicklingError):
            return None

    # -- drawing ----------------------------------------------------------------------------
    def draw_loop(self) -> None:
        """While a tab is connected, sample the shared state once per display period and draw
        what is new, until :meth:`feed` ends. The period stretches while drawing takes more
        than :data:`MAX_DUTY` of a core."""
        period = self.period
        cpu0, wall0 = time.thread_time(), time.perf_counter()
        while not self._stop.is_set():
            t0 = time.perf_counter()
            if self._clients > 0 or self._fresh.is_set():
                self._fresh.clear()
                snap = self.sample()
                if snap is not None:
                    try:
                        self.render(snap, (snap.plan_key, snap.path_q))
                    except Exception as exc:  # a bad frame must not end the view; say it once
                        if not self._warned:
                            self._warned = True
                            print(f"view: a frame could not be drawn: {exc}", file=sys.stderr)
            now = time.perf_counter()
            if now - wall0 >= 1.0:
                share = (time.thread_time() - cpu0) / (now - wall0)
                period = min(max(period * min(max(share / MAX_DUTY, 0.7), 4.0), self.period),
                             1.0)
                cpu0, wall0 = time.thread_time(), now
            self._stop.wait(max(0.0, period - (now - t0)))

    def render(self, snap: ArmSnapshot, path=None) -> None:
        """Update the page from one snapshot; ``path`` (plan key, joint samples (m, n) or None)."""
        scene = self.scene
        scene.set_frames(np.eye(4) if snap.base is None else snap.base,
                         np.eye(4) if snap.uframe is None else snap.uframe)
        tcp = scene.show(snap.q, snap.tool)
        scene.add_trace_point(scene.kin.tool(snap.q)[:3, 3])
        if path is not None and path[0] != scene._path_key:
            scene.set_path(self.path_points(path[1]), path[0])
        # the panel is for reading: at most STATUS_RATE_HZ, at once when the state or line
        # changes; an unchanged panel sends nothing
        now = time.perf_counter()
        key = (snap.state, snap.program, snap.line, snap.fault, snap.note)
        if key != self._status_key or now - self._status_at >= 1.0 / STATUS_RATE_HZ:
            text = status_markdown(snap, tcp, self.robot.joint_names)
            if text != self._status_text:
                self.status.content = self._status_text = text
            self._status_key, self._status_at = key, now

    def path_points(self, path_q: np.ndarray | None) -> np.ndarray | None:
        """TCP positions (m, 3) in the base frame of joint samples (m, n) (None: no path)."""
        if path_q is None or len(path_q) == 0:
            return None
        return np.array([self.scene.kin.tool(q)[:3, 3] for q in path_q])

    def close(self, drawer: threading.Thread | None = None) -> None:
        """Stop drawing (waiting for ``drawer``, the draw loop's thread), then serving."""
        self._stop.set()
        self._fresh.set()
        if drawer is not None:
            drawer.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self.server.stop()
        if self.shared is not None:
            self.shared.close()


def main() -> int:
    """Serve until standard input closes; exit 0, or 1 with a one-line reason on stderr."""
    # the simulation process owns Ctrl-C; it ends us by closing our standard input
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # viser warns when a message is queued for a tab that has just gone: that is expected here
    warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection")
    # Where the cores are contended the simulation goes first. We run in a session of our own,
    # which Linux's autogroup scheduling makes a group of our own: a thread's niceness counts
    # only inside its group, so the group's niceness is lowered too.
    with contextlib.suppress(OSError, AttributeError):
        os.nice(NICENESS)
    with contextlib.suppress(OSError):
        Path("/proc/self/autogroup").write_text(f"{NICENESS}\n")
    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing but messages may go to the pipe
    outlet = _Outlet(stdout)
    start = wire.read_message(stdin)
    if not isinstance(start, wire.Start):
        return 1
    try:
        view = ViewServer(start, outlet)
    except Exception as exc:  # UsageError (port taken, no viser), a robot file error …
        outlet.send(wire.Failed(str(exc)))
        return 1
    outlet.send(wire.Ready(view.port))
    drawer = threading.Thread(target=view.draw_loop, name="vrc-view-draw", daemon=True)
    drawer.start()
    try:
        view.feed(stdin)
    finally:
        view.close(drawer)
    return 0


if __name__ == "__main__":
    try:
        code = main()
    except Exception as exc:  # never a traceback: the run goes on without its view
        print(f"view: the view process failed: {exc}", file=sys.stderr)
        code = 1
    sys.exit(code)
