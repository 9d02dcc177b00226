"""`vrc drives`: the emulated CiA 402 drives of a robot file, with motors, encoders, brakes and
the arm's physics behind them, served on a live CAN bus for any master (a PLC, ros2_canopen,
a motion card, a script with the ``canopen`` package).

One loop in the caller's thread does everything, so nothing needs a lock and no thread can
starve another: it hands every frame that has arrived to the drives (NMT, SDO, RPDOs, SYNC,
heartbeats: communication first), then advances the inner loops and the plant by the wall
clock in steps of the inner period (0.25 ms at 4 kHz), at most 1 ms at a time, so a SYNC is
answered within about a millisecond; with nothing to do it waits for the next frame or step.
This is the real-time pacer at the edge of DESIGN.md "Time": when the host cannot keep up, the
drives' clock slips (counted as overruns) instead of jumping, so the physics stays continuous;
every supervision time (heartbeat consumer 0x1016, SYNC loss 0x1006, following error) runs on
that clock. Only ``--can-log`` has a thread of its own (a tap bus and its Notifier).

``--clock sync`` is for hosts too slow for real time (an emulated guest): every SYNC advances
the drives' clock by one cycle period (0x1006, else 0x60C2) before it is handled, so the plant
runs exactly one cycle at the inner rate between two SYNCs however late the frames are
handled; the frames are handled in their order on the wire. While no SYNC comes for longer
than the SYNC-loss time (before the first SYNC, or when the master loses it) the clock follows
the wall clock again, so the heartbeat and SYNC-loss supervision still expire.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
from vrc.controller.drive_options import (
    ClockMode,
    DriveInjection,
    InjectKind,
    ServeOptions,
    ServeSummary,
    parse_injection,
    parse_nodes,
)
from vrc.controller.errors import ControllerError, UsageError
from vrc.controller.live import parse_bus
from vrc.controller.model.euler import matrix_to_zyz
from vrc.controller.sim import axis_params
from vrc.controller.trace import TraceRow, TraceWriter
from vrc.drives import DriveError, DriveSystem
from vrc.drives.cia402 import EmcyCode, NmtState, State402
from vrc.drives.eds import write_eds
from vrc.drives.node import DYNAMIC

__all__ = ["ClockMode", "DriveInjection", "DriveServer", "DriveServerError", "InjectKind",
           "ServeOptions", "ServeSummary", "parse_injection", "parse_nodes", "plot_session",
           "write_node_eds"]

#: the drives' clock may fall this far behind the wall clock before it slips (s)
MAX_LAG_S = 0.1
#: frames handled before the plant gets its next step, whatever the rate of arrival
MAX_FRAMES_PER_STEP = 256
#: longest stretch of plant time advanced before the frames are looked at again (s)
CHUNK_S = 0.001

_NMT_SHORT = {NmtState.BOOTUP: "BOOT", NmtState.STOPPED: "STOP", NmtState.OPERATIONAL: "OP",
              NmtState.PRE_OPERATIONAL: "PRE"}
_402_SHORT = {
    State402.NOT_READY_TO_SWITCH_ON: "NRDY", State402.SWITCH_ON_DISABLED: "SOD",
    State402.READY_TO_SWITCH_ON: "RTSO", State402.SWITCHED_ON: "SO",
    State402.OPERATION_ENABLED: "OE", State402.QUICK_STOP_ACTIVE: "QSA",
    State402.FAULT_REACTION_ACTIVE: "FRA", State402.FAULT: "FLT",
}


class DriveServerError(ControllerError):
    """The drives cannot be served (bus, robot or option problem); the message says why."""


@dataclass
class _SyncStats:
    """Wall-clock arrival times of the last SYNCs (rate and jitter of the master)."""

    arrivals: deque = field(default_factory=lambda: deque(maxlen=256))
    count: int = 0

    def add(self, t: float) -> None:
        self.arrivals.append(t)
        self.count += 1

    def rate_jitter(self) -> tuple[float, float]:
        """(SYNC rate Hz, jitter ms = max |interval − mean interval|) over the window."""
        if len(self.arrivals) < 3:
            return 0.0, 0.0
        dt = np.diff(np.array(self.arrivals))
        mean = float(np.mean(dt))
        return (1.0 / mean if mean > 0 else 0.0), float(np.max(np.abs(dt - mean))) * 1e3


class DriveServer:
    """The drives of ``options.robot`` on ``options.bus`` (see the module doc).

    ``write(text)`` receives event lines and the status line (default: stdout / stderr).
    """

    def __init__(self, options: ServeOptions,
                 write: Callable[[str], None] | None = None) -> None:
        from vrc.controller.model import load_robot

        self.options = options
        self.write = write or _stdout
        try:
            self.robot = load_robot(options.robot)
        except ControllerError:
            raise
        except (OSError, ValueError) as exc:
            raise UsageError(f"--robot: {exc}") from None
        robot = self.robot
        try:
            self.node_ids = (parse_nodes(options.nodes, robot.dof) if options.nodes
                             else tuple(range(1, robot.dof + 1)))
        except ValueError as exc:
            raise UsageError(f"--nodes: {exc}") from None
        for j in options.inject:
            if j.node not in self.node_ids:
                raise UsageError(f"--inject: no drive {j.node} (nodes {self._ids_text()})")
        if not options.payload_kg >= 0:
            raise UsageError(f"--payload must be ≥ 0 kg, got {options.payload_kg}")
        if not options.inner_rate_hz > 0:
            raise UsageError(f"--inner-rate must be positive, got {options.inner_rate_hz}")
        if not options.sync_loss_periods > 1:
            raise UsageError(f"--sync-loss must be > 1 period, got {options.sync_loss_periods}")
        try:
            self.kind, self.channel = parse_bus(options.bus)
        except ValueError as exc:
            raise UsageError(f"--bus: {exc}") from None
        self.params = axis_params(robot)
        # the plant may carry a payload nobody told the master (nor the drives' EDS) about
        plant = robot.with_payload(options.payload_kg) if options.payload_kg > 0 else robot
        self.bus = self._open_bus()
        self._buses = [self.bus]
        self.system = DriveSystem(
            self.bus, self.params, dynamics=plant, q0=np.array(robot.home, float),
            node_ids=self.node_ids, inner_rate_hz=options.inner_rate_hz,
        )
        self.system.sync_watch.factor = options.sync_loss_periods
        self.system.auto_advance = options.clock is ClockMode.SYNC
        self._last_sync = -1.0  # wall s of the last SYNC handled
        self._stop = threading.Event()
        self._sync = _SyncStats()
        self._sync_cob = self.system.nodes[0].values[(0x1005, 0)] & 0x7FF
        self._injections = sorted(options.inject, key=lambda j: j.at)
        self._seen = [(n.nmt_state, n.state) for n in self.system.nodes]
        self.events: list[str] = []
        self._trace: TraceWriter | None = None
        self._notifiers: list[can.Notifier] = []
        self._loggers: list = []
        self.overruns = 0
        self.wall_s = 0.0
        self._status_shown = False

    def _ids_text(self) -> str:
        return ", ".join(map(str, self.node_ids))

    def _open_bus(self) -> can.BusABC:
        try:
            return can.Bus(interface=self.kind, channel=self.channel)
        except (OSError, can.CanError, ValueError, ImportError) as exc:
            raise DriveServerError(
                f"--bus: cannot open {self.kind} bus {self.channel!r}: {exc}") from None

    # ------------------------------------------------------------------ files

    def write_eds_files(self, folder: Path) -> list[Path]:
        """One EDS per node with its power-on values (node ID, gear, encoder, limits, rated
        torque) as defaults: ``<folder>/<robot>_node<ID>.eds``. Computed process values
        (statusword, actual values) keep the generic default."""
        try:
            return write_node_eds(self.system, folder, self.robot.name)
        except OSError as exc:
            raise UsageError(f"--eds-out: cannot write into {folder}: {exc.strerror}") from None

    # ------------------------------------------------------------------ frames

    def _on_frame(self, msg: can.Message) -> None:
        """Hand the frame to the drives; note SYNCs (statistics, trace row). Whatever a
        master sends, the drives go on serving: a frame they cannot handle is an event line."""
        try:
            self.system.on_message(msg)
        except DriveError as exc:
            self._event(f"frame {msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()} "
                        f"not handled: {exc}")
            return
        if msg.arbitration_id == self._sync_cob and not msg.is_error_frame:
            self._last_sync = time.perf_counter()
            self._sync.add(self._last_sync)
            if self._trace is not None:
                self._trace_row()

    def _trace_row(self) -> None:
        system = self.system
        lp = system.loops
        q = system.plant.q
        demand = np.array(lp.p_dem, float) / np.array(lp.kc)
        tcp = self.robot.fk(q)
        a, e, r = matrix_to_zyz(tcp[:3, :3])
        tcp6 = np.array([tcp[0, 3], tcp[1, 3], tcp[2, 3], a, e, r])
        self._trace.write(TraceRow(system.time, demand, q.copy(), system.plant.qd.copy(),
                                   np.array(system.tau_joint, float), tcp6))

    # ------------------------------------------------------------------ serving

    def stop(self) -> None:
        """End :meth:`serve` at its next step (signal handlers call this)."""
        self._stop.set()

    def serve(self) -> ServeSummary:
        """Boot the nodes and serve until ``until``, :meth:`stop` or Ctrl-C; trace and logs
        are flushed and the buses closed on every exit path."""
        opts = self.options
        try:
            if opts.trace is not None:
                self._trace = TraceWriter(opts.trace, self.robot.dof)
            if opts.can_log is not None:
                self._start_log(opts.can_log)
            self.system.power_on()  # boot-up 0x700+n [00], then PRE-OPERATIONAL
            self._loop()
        except KeyboardInterrupt:
            pass
        finally:
            self.close()
        return self.summary()

    def _loop(self) -> None:
        system = self.system
        recv = self.bus.recv
        on_frame = self._on_frame
        h = system.h
        steps = max(1, round(CHUNK_S / h))
        chunk = steps * h
        until = self.options.until
        start = time.perf_counter()
        slip = 0.0
        next_status = start
        sync_clock = self.options.clock is ClockMode.SYNC
        anchor_wall, anchor_sim = start, system.time
        while not self._stop.is_set():
            for _ in range(MAX_FRAMES_PER_STEP):  # communication first
                msg = recv(timeout=0)
                if msg is None:
                    break
                on_frame(msg)
            now = time.perf_counter()
            if sync_clock:
                # SYNCs drive the clock; once the SYNC is overdue (the SYNC-loss time) the
                # wall clock does, so that the supervision expires
                gap = now - max(self._last_sync, anchor_wall)
                if self._last_sync > anchor_wall:
                    anchor_wall, anchor_sim = self._last_sync, system.time
                overdue = system.sync_watch.factor * system.interpolation_period()
                lag = (anchor_sim + (now - anchor_wall)) - system.time if gap > overdue else 0.0
            else:
                lag = (now - start - slip) - system.time
            if lag >= chunk:
                if lag > MAX_LAG_S and not sync_clock:  # cannot keep up: the clock slips
                    slip += lag - chunk
                    self.overruns += 1
                system.advance(chunk)
            else:  # nothing due: wait for a frame or the next step
                msg = recv(timeout=min(chunk - lag, 0.05))
                if msg is not None:
                    on_frame(msg)
            if self._injections:
                self._inject()
            self._watch_states()
            if until is not None and system.time >= until - 1e-9:
                break
            if self.options.status and now >= next_status:
                next_status = now + 0.25
                self._show_status()
        self.wall_s = time.perf_counter() - start

    def _inject(self) -> None:
        system = self.system
        while self._injections and self._injections[0].at <= system.time + 1e-12:
            j = self._injections.pop(0)
            if j.kind is InjectKind.DRIVE:
                try:
                    code = EmcyCode(j.code)
                except ValueError:
                    code = j.code
                node = system.node(j.node)
                node.fault(code if isinstance(code, EmcyCode) else _RawCode(j.code),
                           f"injected EMCY 0x{j.code:04X}")
            elif j.kind is InjectKind.HEARTBEAT:
                system.stop_heartbeat(j.node)
            elif j.kind is InjectKind.TPDO:
                system.drop_tpdo(j.node, 1, 1)
            else:
                system.kill_node(j.node)
            self._event(f"node {j.node}: injected {j.kind.value}"
                        + (f" EMCY 0x{j.code:04X}" if j.kind is InjectKind.DRIVE else ""))

    def _watch_states(self) -> None:
        for k, node in enumerate(self.system.nodes):
            now = (node.nmt_state, node.state)
            if now == self._seen[k]:
                continue
            self._seen[k] = now
            if node.state in (State402.FAULT_REACTION_ACTIVE, State402.FAULT) and \
                    node.fault_reason:
                code = node.values[(0x603F, 0)]
                self._event(f"node {node.node_id}: {node.state.name} EMCY 0x{code:04X} "
                            f"({node.fault_reason})")

    def _event(self, text: str) -> None:
        line = f"{self.system.time:9.3f} s  {text}"
        self.events.append(line)
        if self._status_shown:
            self.write("\r\x1b[2K")
            self._status_shown = False
        self.write(line + "\n")

    def status_line(self) -> str:
        """NMT and CiA 402 state per node, SYNC rate and jitter, following errors (mrad)."""
        rate, jitter = self._sync.rate_jitter()
        lp = self.system.loops
        cells = []
        for node in self.system.nodes:
            i = node.i
            fe = (lp.p_dem[i] - lp.enc[i]) / lp.kc[i] * 1e3
            cells.append(f"{node.node_id}:{_NMT_SHORT.get(node.nmt_state, '?')}/"
                         f"{_402_SHORT[node.state]} {fe:+.1f}")
        return (f"{self.system.time:8.2f} s  SYNC {rate:6.1f} Hz ±{jitter:5.2f} ms  "
                + "  ".join(cells) + "  (following error mrad)")

    def _show_status(self) -> None:
        self.write("\r\x1b[2K" + self.status_line())
        self._status_shown = True

    def _start_log(self, path: Path) -> None:
        # A tap of its own sees both directions (a socketcan bus does not receive its own
        # frames), in the order of the wire.
        try:
            logger = can.Logger(str(path))
        except (OSError, ValueError) as exc:
            raise UsageError(f"--can-log: cannot write {path}: {exc}") from None
        self._loggers.append(logger)
        tap = self._open_bus()
        self._buses.append(tap)
        # a plain function as listener: Notifier.stop() would stop (close) a Logger before the
        # frames still queued on the tap are written
        self._notifiers.append(can.Notifier(tap, [self._log_frame], timeout=0.05))

    def _log_frame(self, msg: can.Message) -> None:
        for logger in self._loggers:
            logger(msg)

    def close(self) -> None:
        """Stop the threads, flush trace and log, close the buses (idempotent)."""
        if self._status_shown:
            self.write("\r\x1b[2K")
            self._status_shown = False
        for notifier in self._notifiers:
            notifier.stop()
        self._notifiers = []
        if len(self._buses) > 1:  # frames still queued on the tap belong to the log
            tap = self._buses[1]
            while (msg := tap.recv(timeout=0)) is not None:
                for logger in self._loggers:
                    logger(msg)
        for logger in self._loggers:
            logger.stop()
        self._loggers = []
        if self._trace is not None:
            self._trace.close()
        for bus in self._buses:
            bus.shutdown()
        self._buses = []

    def summary(self) -> ServeSummary:
        """The session's figures (valid after :meth:`serve`)."""
        rate, jitter = self._sync.rate_jitter()
        states = tuple(f"{n.node_id}:{_NMT_SHORT.get(n.nmt_state, '?')}/{_402_SHORT[n.state]}"
                       for n in self.system.nodes)
        rows = self._trace.rows if self._trace is not None else 0
        return ServeSummary(self.system.time, self.wall_s, self._sync.count, rate, jitter,
                            self.overruns, tuple(self.events), states, rows)


class _RawCode(int):
    """An EMCY code outside :class:`EmcyCode` (``name`` for the fault reason)."""

    @property
    def name(self) -> str:
        return f"EMCY_0x{int(self):04X}"


def write_node_eds(system: DriveSystem, folder: Path, prefix: str) -> list[Path]:
    """``<folder>/<prefix>_node<ID>.eds`` for every node of ``system``, with the node's present
    values (call it before a master changes them: power-on values) except the computed
    process values (:data:`drives.node.DYNAMIC`); raises OSError."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for node in system.nodes:
        values = {k: v for k, v in node.values.items() if k not in DYNAMIC}
        paths.append(write_eds(folder / f"{prefix}_node{node.node_id}.eds", values, node.node_id))
    return paths


def _stdout(text: str) -> None:
    sys.stdout.write(text)
    sys.stdout.flush()


def plot_session(trace: Path, png: Path, robot: object) -> Path:
    """The 2×2 figure of :func:`controller.plots.plot_trace` for a drives session."""
    from vrc.controller.plots import plot_trace
    from vrc.controller.trace import read_trace

    try:
        return plot_trace(read_trace(trace), png, robot.tau_peak, f"vrc drives: {robot.name}")
    except OSError as exc:
        raise UsageError(f"--plot: cannot write {png}: {exc.strerror}") from None

