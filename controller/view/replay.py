"""Replay of a recorded trace on the 3-D page: a time slider, play/pause, speed and a jump to the
first moment of a program line. The arm is drawn at the trace's *measured* joints; the desired
TCP path (from the trace's reference joints) and the measured TCP trace are drawn whole."""

from __future__ import annotations

import threading
import time

import numpy as np
from vrc.controller.view.live import ArmSnapshot, open_server, status_markdown
from vrc.controller.view.scene import ArmScene
from vrc.controller.view.video import row_at, trace_joints

__all__ = ["ReplayView"]

SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")


class ReplayView:
    """A trace on a viser page at 127.0.0.1:port.

    Args:
        robot: the robot the trace was recorded with (same number of joints).
        trace: columns from :func:`controller.trace.read_trace`.
        port: TCP port (0 = any free one); title: page label.
    """

    def __init__(self, robot, trace: dict, port: int, title: str = "vrc replay"):
        self.robot = robot
        self.t = np.asarray(trace["t"], dtype=float)
        self.q = trace_joints(trace, "q")
        self.q_ref = trace_joints(trace, "qd")
        self.lines = np.asarray(trace.get("line", np.zeros(len(self.t))), dtype=int)
        self.title = title
        self.server = open_server(port, title)
        self.scene = ArmScene(self.server, robot)
        kin = self.scene.kin
        step = max(1, len(self.t) // 600)
        self.scene.set_path(np.array([kin.tool(x)[:3, 3] for x in self.q_ref[::step]]), "plan")
        self.scene.set_trace(np.column_stack([trace["x"], trace["y"], trace["z"]])[::step])
        gui = self.server.gui
        self.status = gui.add_markdown("")
        t0, t1 = float(self.t[0]), float(self.t[-1])
        dt = float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.01
        with gui.add_folder("Replay"):
            self.slider = gui.add_slider("time s", min=t0, max=max(t1, t0 + dt),
                                         step=round(dt, 6), initial_value=t0)
            self.play = gui.add_checkbox("play", initial_value=False)
            self.speed = gui.add_dropdown("speed", SPEEDS, initial_value="1")
            firsts = {}
            for k, line in enumerate(self.lines):
                if line and line not in firsts:
                    firsts[int(line)] = k
            self._line_rows = firsts
            options = ("-", *(str(n) for n in sorted(firsts)))
            self.jump = gui.add_dropdown("jump to line", options, initial_value="-")
        self.slider.on_update(lambda _e: self.show_at(float(self.slider.value)))
        self.jump.on_update(lambda _e: self._jump())
        self._lock = threading.Lock()
        self.shown_row = -1
        self.show_at(t0)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server.get_port()}/"

    def _jump(self) -> None:
        value = self.jump.value
        if value.isdigit():
            k = self._line_rows.get(int(value))
            if k is not None:
                self.play.value = False
                self.slider.value = float(self.t[k])
                self.show_at(float(self.t[k]))

    def show_at(self, ts: float) -> int:
        """Draw the trace row at or before time ts (s); returns the row index."""
        with self._lock:
            k = row_at(self.t, ts)
            if k == self.shown_row:
                return k
            self.shown_row = k
            tcp = self.scene.show(self.q[k])
            snap = ArmSnapshot(t=float(self.t[k]), q=self.q[k], q_ref=self.q_ref[k],
                               state="REPLAY", program=self.title, line=int(self.lines[k]))
            self.status.content = status_markdown(snap, tcp, self.robot.joint_names)
            return k

    def run(self, rate_hz: float = 30.0) -> None:
        """Serve until Ctrl-C, advancing the slider while ``play`` is ticked."""
        period = 1.0 / rate_hz
        last = time.perf_counter()
        while True:
            time.sleep(period)
            now = time.perf_counter()
            if self.play.value:
                t = float(self.slider.value) + float(self.speed.value) * (now - last)
                if t >= self.t[-1]:
                    t, self.play.value = float(self.t[-1]), False
                self.slider.value = t
                self.show_at(t)
            last = now

    def close(self) -> None:
        self.server.stop()
