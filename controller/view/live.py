"""The live view of a running control unit: a viser page on 127.0.0.1, served by its own process.

:class:`LiveView` starts the view process (:mod:`controller.view.server`). The arm's state goes
to it through shared memory (:mod:`controller.view.shared`): in a run, the control loop itself
publishes an :class:`ArmSnapshot` of the unit after a step (:class:`Publisher`, the run's
``progress`` callback: at most once per display period of wall time, :data:`DEFAULT_FPS`, at
most :data:`MAX_RATE_HZ`), and only while a browser tab is connected and only when the page
would show a change (a joint moved by more than :data:`Q_DISPLAY_STEP`, the program's state or
line changed; else once per :data:`STILL_PERIOD_S` for the clock). The simulation's process has
no thread of the view's that takes its interpreter lock, and writes nothing it could wait on:
the view process samples the block at the display rate on its own core, and a slow one drops
frames, never holds up the run. With no tab connected nothing is sampled or written. The
pendant (whose loop waits for its user) has a sampling thread instead (:meth:`LiveView.attach`).
The pipe to the view process carries the rest — start-up, work cell, pendant console lines one
way; tab counts and web pendant lines the other — and a dead view process is reported on
stderr while the run goes on.
"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from vrc.controller.errors import UsageError

__all__ = ["DEFAULT_FPS", "MAX_RATE_HZ", "Q_DISPLAY_STEP", "ArmSnapshot", "LiveView", "Publisher",
           "open_server", "snapshot_of", "status_markdown"]

MAX_RATE_HZ = 30.0
# Frames per second of the page by default (snapshots sent, and the browser's own frame rate,
# see controller.view.pacing): enough to follow a motion by eye; with software WebGL each frame
# of the page costs ~45 ms of CPU (controller.view.client), and the browser competes with the
# simulation for the cores
DEFAULT_FPS = 10.0
Q_DISPLAY_STEP = 1e-4  # rad: a smaller joint motion is not drawn (0.1 mm at 1 m)
STILL_PERIOD_S = 1.0  # s: a snapshot this often while nothing visible changes (the panel's clock)
TAKEOVER_PERIODS = 3.0  # display periods without a publisher call: the sampler publishes
SWITCH_INTERVAL_S = 0.001  # in the view process only (see open_server)
START_TIMEOUT_S = 120.0  # the view process imports viser and Pinocchio: slow on a busy machine
_PATH_SAMPLES = 120  # points per planned trajectory
_SERVER_LOCK = threading.Lock()  # one viser server constructed at a time (see open_server)


@dataclass(frozen=True, eq=False)
class ArmSnapshot:
    """What the page shows at one instant (SI units; poses (4, 4) in the frames named).

    ``q``/``q_ref`` (n,) measured and reference joints [rad]; ``plan`` the queued trajectories
    (objects with ``duration`` and ``sample_many``; in this process only), ``plan_key``
    identifies them; ``path_q`` (m, n) joint samples of the plan [rad], as the view process
    reads them (with ``plan=()``); ``base``,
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
    path_q: np.ndarray | None = None


_POSES: dict[str, tuple[tuple, np.ndarray]] = {}  # sysvar → (its fields, pose): they rarely change


def _sysvar_pose(runtime, name: str) -> np.ndarray | None:
    from vrc.controller.arm_port import pose_of_position

    value = None if runtime is None else runtime.sysvars.get(name)
    if value is None or not hasattr(value, "x"):
        return None
    key = (value.x, value.y, value.z, value.a, value.e, value.r)
    cached = _POSES.get(name)
    if cached is None or cached[0] != key:
        cached = _POSES[name] = (key, pose_of_position(value))
    return cached[1]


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
    # only the view's own threads run here (the view process, or a replay): a short GIL switch
    # interval keeps the server's I/O thread responsive while the drawing thread works
    sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL_S))
    from vrc.controller.view.client import our_client

    try:
        # the page with our script first (software WebGL: no antialiasing, fewer pixels)
        with _SERVER_LOCK, our_client():
            server = viser.ViserServer(host="127.0.0.1", port=port, label=title, verbose=False)
    except OSError as exc:
        raise UsageError(f"--view: cannot serve on 127.0.0.1:{port}: {exc}") from None
    server.gui.configure_theme(control_width="large")
    return server




def robot_source(robot) -> str:
    """What the view process passes to ``load_robot`` to get ``robot`` again: its file's path,
    else its name."""
    spec = getattr(robot, "spec", None)
    for path in (getattr(spec, "path", ""), getattr(robot, "path", "")):  # Robot, FiveBar
        if isinstance(path, str | Path) and str(path) and Path(path).is_file():
            return str(Path(path).resolve())
    return robot.name


def path_joints(plan) -> np.ndarray | None:
    """Joint samples (m, n) [rad] along the queued trajectories (None: nothing planned)."""
    if not plan:
        return None
    qs = [np.asarray(traj.sample_many(np.linspace(0.0, float(traj.duration), _PATH_SAMPLES)).q)
          for traj in plan]
    return np.concatenate(qs, axis=0)


class LiveView:
    """The live page of ``robot``, served by a view process, which reads the arm's state from
    shared memory (:mod:`controller.view.shared`).

    What writes the state there: :meth:`publisher` — a ``progress`` callback for
    :meth:`ControlUnit.run`, so the control loop publishes at its own pace, on its own thread —
    or :meth:`attach`, a thread that samples a source at the display rate (the pendant, whose
    loop waits for its user anyway).

    Args:
        robot: :class:`controller.model.Robot` (the view process loads its own copy).
        port: TCP port on 127.0.0.1 (0 = any free one).
        title: page label.
        rate_hz: frames per second of the page (state published, and the browser's frame
            rate); None: :data:`DEFAULT_FPS`, and the browser's frames at most
            :data:`~controller.view.pacing.SOFTWARE_FPS` under a software renderer; capped at
            :data:`MAX_RATE_HZ`.
        pendant: serve the web pendant (:class:`~controller.view.wire.PendantSetup`); its lines
            arrive in :attr:`commands` (a :class:`~controller.view.web_pendant.CommandQueue`).

    Raises:
        UsageError: the view cannot start (no viser, port taken, …), with the reason.
    """

    def __init__(self, robot, port: int = 8080, title: str = "vrc",
                 rate_hz: float | None = None, pendant=None):
        from vrc.controller.view import wire
        from vrc.controller.view.pacing import SOFTWARE_FPS
        from vrc.controller.view.shared import SharedState
        from vrc.controller.view.web_pendant import CommandQueue

        self.robot = robot
        # the default rate drops under a software renderer (controller.view.pacing); a rate
        # the user gave is kept everywhere
        software = SOFTWARE_FPS if rate_hz is None else None
        if rate_hz is None:
            rate_hz = DEFAULT_FPS
        if not float(rate_hz) > 0.0:
            raise UsageError(f"--view-fps must be positive, got {rate_hz:g}")
        self.period = 1.0 / min(float(rate_hz), MAX_RATE_HZ)
        self.rate_hz = 1.0 / self.period
        self.commands = CommandQueue() if pendant is not None else None
        self.frames = 0  # snapshots published (for tests and the bench)
        self.offers = 0  # times a snapshot was taken to publish (for tests)
        self.clients = 0  # browser tabs connected, as the view process last said
        self.last: ArmSnapshot | None = None
        self.alive = True
        self._stop = threading.Event()
        self._watched = threading.Event()  # at least one tab is connected
        self._held = False  # hold(True): publish nothing for now
        self._loop_at = -math.inf  # wall time of the control loop's last publisher call
        self._writer = threading.Lock()  # the shared block has one writer at a time
        self._pipe_lock = threading.Lock()
        self._sent_key: tuple | None = None
        self._shown: tuple | None = None  # (q (n,), status key, wall time) of the last one sent
        self._closing = False
        self._threads: list[threading.Thread] = []
        try:
            self.shared = SharedState.create()
        except OSError as exc:
            raise UsageError(f"--view: no shared memory for the view: {exc}") from None
        try:
            # a session of its own: Ctrl-C at the terminal is ours to handle; the view process
            # ends when we close its standard input (also when we die)
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "vrc.controller.view.server"], stdin=subprocess.PIPE,
                stdout=subprocess.PIPE, bufsize=0, start_new_session=True,
                pass_fds=(self.shared.fd,), env={**os.environ, "PYTHONUNBUFFERED": "1"})
        except OSError as exc:
            self.shared.close()
            raise UsageError(f"--view: cannot start the view process: {exc}") from None
        self._pipe = self._proc.stdin
        first: queue.SimpleQueue = queue.SimpleQueue()
        self._spawn(self._receive, "vrc-view-recv", first)
        self._send(wire.Start(robot_source(robot), int(port), title, self.rate_hz, pendant,
                              self.shared.fd, software))
        try:
            answer = first.get(timeout=START_TIMEOUT_S)
        except queue.Empty:
            answer = None
        if not isinstance(answer, wire.Ready):
            self.close()
            reason = answer.message if isinstance(answer, wire.Failed) else \
                "the view process did not start"
            raise UsageError(reason if reason.startswith("--view") else f"--view: {reason}")
        self.port = answer.port

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    @property
    def watched(self) -> bool:
        """Whether a tab is connected and the view is not held (else nothing is published)."""
        return self._watched.is_set() and not self._held and self.alive

    def _spawn(self, target, name: str, *args) -> None:
        thread = threading.Thread(target=target, name=name, args=args, daemon=True)
        thread.start()
        self._threads.append(thread)

    # -- the state, through shared memory -------------------------------------------------------
    def publisher(self, progress: Callable[[float], None] | None = None, unit=None):
        """A ``progress`` callback for :meth:`ControlUnit.run` that publishes ``unit``'s state
        (:func:`snapshot_of`) from the control loop itself, then calls ``progress`` (simulated
        time [s]) if given. See :class:`Publisher`. While it is being called, a sampling
        thread (:meth:`attach`) only watches: it publishes again once the loop has not called
        for :data:`TAKEOVER_PERIODS` display periods (the run has ended: its last state)."""
        self._loop_at = time.perf_counter()
        return Publisher(self, unit, progress)

    def attach(self, source: Callable[[], ArmSnapshot | None]) -> None:
        """Publish ``source()`` at the display rate from a thread of ours (while watched, and
        while no :meth:`publisher` is being called)."""
        self._spawn(self._sampler, "vrc-view-sample", source)

    def _sampler(self, source) -> None:
        next_at = time.perf_counter()
        while not self._stop.is_set() and self.alive:
            if not self._watched.is_set():
                self._watched_or_stop()
                next_at = time.perf_counter()
                continue
            now = time.perf_counter()
            quiet = TAKEOVER_PERIODS * self.period - (now - self._loop_at)
            if quiet > 0:  # the control loop publishes: look again when it could have stopped
                self._stop.wait(quiet)
                next_at = time.perf_counter()
                continue
            self.offer(source)
            next_at += self.period
            delay = next_at - time.perf_counter()
            if delay < 0:  # fell behind (busy machine): skip frames, never queue them
                next_at, delay = time.perf_counter(), 0.0
            self._stop.wait(delay)

    def _watched_or_stop(self) -> None:
        while not (self._stop.is_set() or self._watched.wait(0.5)):
            pass  # a closed tab costs nothing: no sampling

    def offer(self, source: Callable[[], ArmSnapshot | None]) -> bool:
        """Take ``source()`` and publish it if a tab is watching and the page would show it
        differently (a joint moved by :data:`Q_DISPLAY_STEP`, the panel changed, or
        :data:`STILL_PERIOD_S` has passed). Never raises: a unit between states is skipped."""
        if not self.watched:
            return False
        with self._writer:  # one writer at a time (a sampler hands over to a publisher)
            try:
                self.offers += 1
                snap = source()
                if snap is None:
                    return False
                path = None
                if snap.plan_key != self._sent_key:
                    path = path_joints(snap.plan)
                    self._sent_key = snap.plan_key
                if path is None and not self._visible_change(snap):
                    return False
                self.shared.publish(snap, path)
            except Exception:  # the unit may be between states; the next offer will do
                return False
            self.last = snap
            self.frames += 1
            return True

    def hold(self, held: bool) -> None:
        """Stop (True) or resume (False) publishing; the page keeps the last state."""
        self._held = bool(held)
        if not held:
            self._shown = None  # the next offer is published

    def _visible_change(self, snap: ArmSnapshot) -> bool:
        """Whether the page would show ``snap`` differently from the last snapshot sent (and
        if so, remember it as sent)."""
        now = time.perf_counter()
        key = (snap.state, snap.program, snap.line, snap.override, snap.fault, snap.note,
               tuple(snap.outputs.items()),
               *(None if p is None else p.tobytes() for p in (snap.base, snap.uframe, snap.tool)))
        shown = self._shown
        if (shown is not None and key == shown[1] and now - shown[2] < STILL_PERIOD_S
                and shown[0].shape == snap.q.shape
                and float(np.max(np.abs(snap.q - shown[0]), initial=0.0)) < Q_DISPLAY_STEP):
            return False
        self._shown = (np.array(snap.q, dtype=float), key, now)
        return True

    # -- other messages, through the pipe -------------------------------------------------------
    def show_cell(self, cell) -> None:
        """Draw a work cell's obstacles and surfaces on the page."""
        from vrc.controller.view.wire import ShowCell

        self._send(ShowCell(cell))

    def show(self, line: str, reply: str) -> None:
        """Log a pendant command and its reply on the page's console (any origin)."""
        from vrc.controller.view.wire import PendantLog

        self._send(PendantLog(line, reply))

    def _send(self, message) -> None:
        from vrc.controller.view.wire import write_message

        if not self.alive:
            return
        with self._pipe_lock:
            try:
                write_message(self._pipe, message)
            except (OSError, ValueError):  # the view process has gone; _receive reports it
                self.alive = False

    # -- from the view process ------------------------------------------------------------------
    def _receive(self, first: queue.SimpleQueue) -> None:
        from vrc.controller.view import wire
        from vrc.controller.view.web_pendant import Origin

        started = False
        while True:
            msg = wire.read_message(self._proc.stdout)
            if msg is None:
                break
            if not started:
                started = True
                first.put(msg)
            elif isinstance(msg, wire.Clients):
                self.clients = msg.count
                if msg.count > 0:
                    self._shown = None  # a new tab: the next offer is published
                    self._watched.set()
                else:
                    self._watched.clear()
            elif isinstance(msg, wire.PendantLine) and self.commands is not None:
                self.commands.put(msg.line, Origin.WEB)
        self.alive = False
        self._watched.clear()
        if not started:
            first.put(None)
        elif not self._closing:
            code = self._proc.poll()
            how = "" if code is None else f" (exit status {code})"
            print(f"view: the view process has ended{how}; the run goes on without the page",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        """Stop publishing and end the view process (idempotent)."""
        if self._closing:
            return
        self._closing = True
        self._stop.set()
        self._watched.set()  # (wakes a waiting sampler)
        for thread in self._threads:
            if thread.name == "vrc-view-sample":
                thread.join(timeout=2.0)
        self.alive = False
        with self._pipe_lock, contextlib.suppress(OSError, ValueError):
            self._pipe.close()  # end of input: the view process stops its server and exits
        try:
            self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(timeout=5.0)
        for thread in self._threads:
            thread.join(timeout=2.0)
        with contextlib.suppress(OSError, ValueError):
            self._proc.stdout.close()
        self.shared.close()


class Publisher:
    """The control loop's side of the view: called after every step of
    :meth:`ControlUnit.run` with the simulated time [s] (its ``progress`` callback).

    At most once per display period of wall time, while a tab is watching, it takes
    :func:`snapshot_of` ``unit`` and publishes it (:meth:`LiveView.offer`: about 0.1 ms, some
    ten times a second, only when the page would show something new); otherwise a call
    costs a clock read. It leaves the unit's blocks of bus cycles alone: with blocks of 0.5 s
    simulated a page may move in steps of up to a block at a low real-time factor, but smaller
    blocks would cost the simulation (measured: a limit of 37 cycles instead of 125 made the
    control loop's CPU per simulated second 30 % larger). Calls ``progress(t)`` first when
    given.
    """

    def __init__(self, view: LiveView, unit, progress: Callable[[float], None] | None = None):
        self.view = view
        self.progress = progress
        self.every = view.period  # s of wall time between two offers
        self._next = 0.0
        self._source = (lambda: snapshot_of(unit)) if unit is not None else None
        self.published = 0  # states this publisher wrote (for tests and the bench)
        self.spent = 0.0  # s of the control loop thread's CPU in offers (for the bench)

    def __call__(self, sim_t: float) -> None:
        if self.progress is not None:
            self.progress(sim_t)
        now = time.perf_counter()
        view = self.view
        view._loop_at = now
        if now < self._next:
            return
        self._next = now + self.every
        if self._source is not None and view.watched:
            cpu0 = time.thread_time()
            if view.offer(self._source):
                self.published += 1
            self.spent += time.thread_time() - cpu0
