"""Offscreen video of a trace: matplotlib 3-D on the Agg canvas (no display, no GPU, no browser).

Each frame draws the arm's link centre lines as thick strokes (width from the visual model's
link radius), the joints as dots, the desired TCP path (dashed blue) and the measured TCP trace
up to the frame's time (red). GIF through Pillow; MP4 (H.264) through the ``ffmpeg`` program.
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from vrc.controller.errors import UsageError
from vrc.controller.model.visual import ArmKinematics, visual_model

__all__ = ["VIDEO_SUFFIXES", "ArmRenderer", "frame_times", "trace_joints", "write_video"]

VIDEO_SUFFIXES = (".gif", ".mp4")


def trace_joints(trace: dict, prefix: str = "q") -> np.ndarray:
    """Joint columns ``q1..qn`` (or ``qd1..``) of a trace as an (m, n) array."""
    n = sum(1 for k in trace if k.startswith("qd") and k[2:].isdigit())
    return np.column_stack([trace[f"{prefix}{i}"] for i in range(1, n + 1)])


def frame_times(duration: float, fps: float) -> np.ndarray:
    """Frame instants (s) 0, 1/fps, … up to ``duration``, the last one at ``duration``."""
    count = max(1, int(np.floor(duration * fps + 1e-9)) + 1)
    ts = np.arange(count) / fps
    if ts[-1] < duration - 1e-9:
        ts = np.append(ts, duration)
    return ts


class ArmRenderer:
    """Draws a robot at given joints into an RGB image.

    Args:
        robot: :class:`controller.model.Robot`.
        size: (width, height) pixels (even numbers, for H.264).
        path: optional (m, 3) desired TCP path drawn behind the arm.
    """

    def __init__(self, robot, size: tuple[int, int] = (640, 480), path: np.ndarray | None = None):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.robot = robot
        self.kin = ArmKinematics(robot)
        self.visual = visual_model(robot)
        w, h = size
        dpi = 100
        self.size = (w, h)
        self.fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0.0, 0.0, 1.0, 0.93), projection="3d")
        self.ax = ax
        r = self.visual.reach
        ax.set_xlim(-0.8 * r, 0.8 * r)
        ax.set_ylim(-0.8 * r, 0.8 * r)
        ax.set_zlim(-0.05 * r, 1.15 * r)
        ax.set_box_aspect((1.6, 1.6, 1.2))
        ax.view_init(elev=22, azim=-55)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        # a stroke of the link's diameter: points per metre at this scale (approximate)
        px_per_m = 0.55 * min(w, h) / (1.6 * r)
        self._links = []
        for link in self.visual.links[1:]:
            width = max(2.0, 2 * link.radius * px_per_m * 72 / dpi)
            for _ in link.segments:
                (art,) = ax.plot([], [], [], "-", color="#e67814", lw=width,
                                 solid_capstyle="round")
                self._links.append((link.index, art))
        (self._joints,) = ax.plot([], [], [], "o", color="#3c3c46", ms=5)
        (self._trace,) = ax.plot([], [], [], "-", color="#dc1e1e", lw=1.2)
        if path is not None:
            ax.plot(path[:, 0], path[:, 1], path[:, 2], "--", color="#2878ff", lw=0.8)
        ax.plot([0], [0], [0], "s", color="#3c3c46", ms=9)
        self._title = self.fig.text(0.02, 0.955, "", fontsize=10, family="monospace")

    def segments(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """The link centre lines at joints q (n,): (start (3,), end (3,)) in the base frame,
        base to tip; the last one ends at the TCP when the robot has a tool offset."""
        frames = self.kin.link_frames(q)
        out = []
        for link in self.visual.links[1:]:
            t = frames[link.index]
            for p0, p1 in link.segments:
                out.append((t[:3, :3] @ p0 + t[:3, 3], t[:3, :3] @ p1 + t[:3, 3]))
        return out

    def draw(self, q: np.ndarray, title: str = "", trace: np.ndarray | None = None) -> None:
        """Put the arm at q (n,) rad; ``trace`` (m, 3) is the TCP path so far."""
        segs = self.segments(np.asarray(q, dtype=float))
        for (_idx, art), (p0, p1) in zip(self._links, segs, strict=True):
            art.set_data_3d([p0[0], p1[0]], [p0[1], p1[1]], [p0[2], p1[2]])
        frames = self.kin.link_frames(q)
        joints = frames[1:, :3, 3]
        self._joints.set_data_3d(joints[:, 0], joints[:, 1], joints[:, 2])
        if trace is not None and len(trace):
            self._trace.set_data_3d(trace[:, 0], trace[:, 1], trace[:, 2])
        else:
            self._trace.set_data_3d([], [], [])
        self._title.set_text(title)

    def render(self, q: np.ndarray, title: str = "", trace: np.ndarray | None = None
               ) -> np.ndarray:
        """The image (height, width, 3) uint8 of the arm at q (n,) rad."""
        self.draw(q, title, trace)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def _frames(robot, trace: dict, fps: float, size, title: str) -> Iterator[np.ndarray]:
    t = np.asarray(trace["t"])
    q = trace_joints(trace, "q")
    qd = trace_joints(trace, "qd")
    kin = ArmKinematics(robot)
    step = max(1, len(t) // 400)
    path = np.array([kin.tool(x)[:3, 3] for x in qd[::step]])
    tcp = np.column_stack([trace["x"], trace["y"], trace["z"]])
    renderer = ArmRenderer(robot, size, path)
    lines = np.asarray(trace.get("line", np.zeros(len(t))))
    for ts in frame_times(float(t[-1] - t[0]), fps) + t[0]:
        k = row_at(t, ts)
        label = f"{title}  t {t[k]:6.2f} s  line {int(lines[k])}"
        yield renderer.render(q[k], label, tcp[: k + 1])


def row_at(t: np.ndarray, ts: float) -> int:
    """Index of the last trace row at or before time ts (s) (the first row before the start)."""
    return int(np.clip(np.searchsorted(t, ts + 1e-9, side="right") - 1, 0, len(t) - 1))


def write_video(robot, trace: dict, path: Path, fps: float = 15.0,
                size: tuple[int, int] = (640, 480), title: str = "") -> int:
    """Render a trace (from :func:`controller.trace.read_trace`) to ``path`` (.gif or .mp4);
    returns the number of frames. Frame k shows the trace row at or before k / fps seconds."""
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise UsageError(f"--video: use a .gif or .mp4 file, got {path}")
    if len(trace["t"]) == 0:
        raise UsageError("--video: the trace has no rows")
    frames = _frames(robot, trace, fps, size, title)
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        try:
            images[0].save(path, save_all=True, append_images=images[1:],
                           duration=round(1000 / fps), loop=0)
        except OSError as exc:
            raise UsageError(f"--video: cannot write {path}: {exc}") from None
        return len(images)
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise UsageError("--video: .mp4 needs the ffmpeg program (apt-get install ffmpeg); "
                         "or write a .gif")
    w, h = size
    cmd = [ffmpeg, "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-", "-an", "-vcodec", "libx264",
           "-pix_fmt", "yuv420p", str(path)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    count = 0
    try:
        for f in frames:
            proc.stdin.write(f.tobytes())
            count += 1
    except BrokenPipeError:
        pass
    finally:
        proc.stdin.close()
        err = proc.stderr.read().decode(errors="replace")
        proc.wait()
    if proc.returncode != 0:
        raise UsageError(f"--video: ffmpeg failed on {path}: {err.strip()}")
    return count
