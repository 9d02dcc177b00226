"""The live view of a running control unit: a viser page on 127.0.0.1, fed by a sampler thread.

The control loop never calls into the view. A daemon thread wakes at the display rate (≤ 30 Hz,
lower while the view's threads use more than :data:`MAX_DUTY` of the wall time),
reads a :class:`ArmSnapshot` of the unit (plain attribute reads: the loop replaces its arrays
each cycle instead of writing into them) and updates the page; with no browser connected it
reads nothing and sends nothing. Kinematics for drawing run on the view's own Pinocchio data
(:class:`controller.model.visual.ArmKinematics`), never on the controller's.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from vrc.controller.errors import UsageError
from vrc.controller.view.scene import ArmScene

__all__ = ["MAX_RATE_HZ", "ArmSnapshot", "LiveView", "open_server", "snapshot_of",
           "status_markdown"]

MAX_RATE_HZ = 30.0
MAX_DUTY = 0.03  # share of wall time the view's threads may spend (sampler + server)
SWITCH_INTERVAL_S = 0.001
_PATH_SAMPLES = 120  # points per planned trajectory


@dataclass(frozen=True, eq=False)
class ArmSnapshot:
    """What the page shows at one instant (SI units; poses (4, 4) in the frames named).

    ``q``/``q_ref`` (n,) measured and reference joints [rad]; ``plan`` the queued trajectories
    (objects with ``duration`` and ``sample_many``), ``plan_key`` identifies them; ``base``,
    ``uframe`` ($BASE, $UFRAME in the world) and ``tool`` ($TOOL, flange → TCP) or None for the
    defaults; ``bus_load`` 0..1 of the last cycle; ``outputs`` the set I/O ports.
    """

    t: float
    q: np.ndarray
    q_ref: np.ndarray | None = None
    state: str = ""
    program: str = ""
    line: int = 0
    override: float = 100.0
    bus_load: float | None = None
    fault: str = ""
    plan: tuple = ()
    plan_key: tuple = ()
    base: np.ndarray | None = None
    uframe: np.ndarray | None = None
    tool: np.ndarray | None = None
    outputs: dict = field(default_factory=dict)
    note: str = ""


def _sysvar_pose(runtime, name: str) -> np.ndarray | None:
    from vrc.controller.arm_port import pose_of_position

    value = None if runtime is None else runtime.sysvars.get(name)
    if value is None or not hasattr(value, "x"):
        return None
    return pose_of_position(value)


def snapshot_of(unit) -> ArmSnapshot:
    """A snapshot of a :class:`controller.unit.ControlUnit` (safe from another thread)."""
    rt = unit.runtime
    line = 0
    with contextlib.suppress(Exception):  # the runtime may be mid-step: the line is cosmetic
        line = rt.current_line() if rt is not None else 0
    hub = getattr(getattr(unit.servo, "system", None), "hub", None)
    stats = getattr(hub, "cycle_stats", None)
    plan = unit.queue.planned()
    return ArmSnapshot(
        t=unit.time, q=np.array(unit.q), q_ref=np.array(unit.q_ref), state=unit.state.value,
        program=unit.program_name, line=line, override=float(unit._arm_ovr),
        bus_load=None if stats is None else stats.load, fault=unit.fault or str(unit.error or ""),
        plan=plan, plan_key=tuple(id(p) for p in plan),
        base=_sysvar_pose(rt, "$BASE"), uframe=_sysvar_pose(rt, "$UFRAME"),
        tool=_sysvar_pose(rt, "$TOOL"), outputs=dict(unit.io.snapshot()),
    )


def status_markdown(snap: ArmSnapshot, tcp: np.ndarray, joint_names) -> str:
    """The status panel: program, line, state, override, joints and following errors, TCP, bus
    load (joint values in degrees, TCP in mm)."""
    head = (f"**{snap.state or '-'}** · program **{snap.program or '-'}** line **{snap.line}**"
            f" · ovr {snap.override:g} % · t {snap.t:.2f} s")
    rows = ["| joint | q [deg] | error [deg] |", "|---|---:|---:|"]
    err = None if snap.q_ref is None else np.degrees(snap.q_ref - snap.q)
    for k, name in enumerate(joint_names):
        e = "" if err is None else f"{err[k]:+.3f}"
        rows.append(f"| {name} | {np.degrees(snap.q[k]):.2f} | {e} |")
    x, y, z = 1e3 * tcp[:3, 3]
    tail = [f"TCP {x:.1f} {y:.1f} {z:.1f} mm"]
    if snap.bus_load is not None:
        tail.append(f"bus load {100 * snap.bus_load:.1f} %")
    lines = [head, "", *rows, "", " · ".join(tail)]
    if snap.outputs:
        lines += ["", " ".join(f"`{k}={int(v) if isinstance(v, bool) else v}`"
                              for k, v in snap.outputs.items())]
    if snap.fault:
        lines += ["", f"**fault:** {snap.fault}"]
    if snap.note:
        lines += ["", snap.note]
    return "\n".join(lines)


def open_server(port: int, title: str):
    """A viser server on 127.0.0.1:port (0 = any free port); UsageError if viser is missing."""
    try:
        import viser
    except ImportError:
        raise UsageError("--view needs the 'viser' package (pip install viser)") from None
    import rich

    # viser prints its banner and "Server stopped" through rich's global console, to stdout,
    # which is the pendant's and `vrc run`'s output: we print the URL ourselves
    rich.reconfigure(quiet=True)
    # the control loop is CPU-bound; a short GIL switch interval lets the server's I/O thread
    # serve the page while it runs (the default 5 ms starves it on a busy machine)
    sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL_S))
    try:
        server = viser.ViserServer(host="127.0.0.1", port=port, label=title, verbose=False)
    except OSError as exc:
        raise UsageError(f"--view: cannot serve on 127.0.0.1:{port}: {exc}") from None
    server.gui.configure_theme(control_width="large")
    return server


def _thread_cpu_clock(ident: int | None):
    """The CPU-time clock of a thread (Linux), or None where there is none."""
    try:
        return time.pthread_getcpuclockid(ident)
    except (AttributeError, OSError, TypeError):
        return None


def _others_cpu(main_clock) -> float | None:
    """CPU seconds of the process's threads other than the control loop's (None: unknown)."""
    if main_clock is None:
        return None
    return time.process_time() - time.clock_gettime(main_clock)


class LiveView:
    """A page showing ``robot`` as :meth:`attach`'s source says, at ``rate_hz`` (≤ 30).

    Args:
        robot: :class:`controller.model.Robot` (drawn with its own kinematics data).
        port: TCP port on 127.0.0.1 (0 = any free one).
        title: page label.
        rate_hz: display rate; capped at :data:`MAX_RATE_HZ`.
    """

    def __init__(self, robot, port: int = 8080, title: str = "vrc", rate_hz: float = 30.0):
        self.robot = robot
        self.server = open_server(port, title)
        self.scene = ArmScene(self.server, robot)
        self.status = self.server.gui.add_markdown("*waiting for the controller*")
        self.period = 1.0 / min(float(rate_hz), MAX_RATE_HZ)
        self._source: Callable[[], ArmSnapshot | None] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames = 0  # updates sent (for tests and the bench)
        self.rate_hz = 1.0 / self.period  # the display rate in force
        self._main_ident = threading.main_thread().ident
        self.last: ArmSnapshot | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server.get_port()}/"

    def attach(self, source: Callable[[], ArmSnapshot | None]) -> None:
        """Start sampling ``source()`` on the view's thread."""
        self._source = source
        self._thread = threading.Thread(target=self._loop, name="vrc-view", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        # The display rate gives way when the view is expensive (slow or busy machine): the CPU
        # of every thread but the control loop's (this sampler, viser's server and its workers)
        # is kept at about MAX_DUTY of the wall time, so the control loop keeps the rest.
        main_clock = _thread_cpu_clock(self._main_ident)
        period = self.period
        next_at = time.perf_counter()
        mark = (next_at, _others_cpu(main_clock))
        while not self._stop.is_set():
            next_at += period
            delay = next_at - time.perf_counter()
            if delay < 0:  # fell behind (busy machine): skip frames, never queue them
                next_at = time.perf_counter()
                delay = 0.0
            if self._stop.wait(delay):
                break
            now, others = time.perf_counter(), _others_cpu(main_clock)
            if now - mark[0] >= 0.25 and others is not None:
                # proportional: the period scales with the measured share over the target
                share = (others - mark[1]) / (now - mark[0])
                factor = min(max(share / MAX_DUTY, 0.7), 4.0)
                period = min(max(period * factor, self.period), 2.0)
                mark = (now, others)
            self.rate_hz = 1.0 / period
            if not self.server.get_clients():
                continue  # nobody is looking: read nothing, send nothing
            try:
                snap = self._source()
            except Exception:  # the unit may be between states; the next frame will do
                continue
            if snap is not None:
                self.render(snap)

    def render(self, snap: ArmSnapshot) -> None:
        """Update the page from one snapshot."""
        scene = self.scene
        scene.set_frames(np.eye(4) if snap.base is None else snap.base,
                         np.eye(4) if snap.uframe is None else snap.uframe)
        tcp = scene.show(snap.q, snap.tool)
        scene.add_trace_point(scene.kin.tool(snap.q)[:3, 3])
        if snap.plan_key != scene._path_key:
            scene.set_path(self._plan_points(snap.plan), snap.plan_key)
        self.status.content = status_markdown(snap, tcp, self.robot.joint_names)
        self.last = snap
        self.frames += 1

    def _plan_points(self, plan) -> np.ndarray | None:
        if not plan:
            return None
        pts = []
        for traj in plan:
            ts = np.linspace(0.0, float(traj.duration), _PATH_SAMPLES)
            qs = traj.sample_many(ts).q
            pts.extend(self.scene.kin.tool(q)[:3, 3] for q in qs)
        return np.array(pts)

    def close(self) -> None:
        """Stop sampling and serving (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.server is not None:
            self.server.stop()
            self.server = None
