"""The control unit: interpreter → planner → servo → CANopen master → drives and plant, on one
virtual clock.

Per bus cycle (the SYNC period of the control law's bus profile):

1. on every interpolation tick (100 Hz by default): the I/O scenario's due events, hand
   completions, then one interpreter step (condition scan + statements until they wait);
2. the motion queue advances its path clock and gives the joint reference (now, and ahead by
   the servo's known latencies);
3. one lock-step bus cycle: SYNC → TPDOs → servo law → RPDOs → drives and plant advance;
4. supervision (drive faults → controlled stop, exit 3) and the trace row.

States (:class:`UnitState`): drives on/off, program running, held, paused, ended, error, and the
emergency stop. Everything runs on the virtual clock; ``--realtime`` only paces it at the edge.
"""

from __future__ import annotations

import bisect
import contextlib
import gc
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np
from vrc.controller.arm_port import ArmAdapter
from vrc.controller.devices.wallclock import Pacer
from vrc.controller.errors import UsageError
from vrc.controller.io_image import IoImage
from vrc.controller.io_scenario import IoEngine, IoScenario, PortKind, Signal, load_scenario
from vrc.controller.master import MasterState
from vrc.controller.model import DEFAULT_ROBOT, load_robot
from vrc.controller.model.euler import matrix_to_zyz
from vrc.controller.motion import JOINT_TOLERANCE, EntryState, MotionQueue
from vrc.controller.path_error import SCREEN_MIN, ToolPositions, block_max_error
from vrc.controller.servo import ControlLaw, JointReference, ServoError
from vrc.interpreter.ports import HandAction
from vrc.interpreter.sysvars import (
    SYS_STATE_ALARM,
    SYS_STATE_AUTO,
    SYS_STATE_DRIVES_OFF,
    SYS_STATE_START,
)
from vrc.planner.blend import join

__all__ = ["ControlUnit", "ExitCode", "InjectKind", "Injection", "RunOptions", "RunSummary",
           "UnitState"]


class ExitCode(int, Enum):
    """Exit codes of `vrc run` (shared/DESIGN.md)."""

    ENDED = 0
    PROGRAM_ERROR = 1
    USAGE = 2
    FAULT = 3


class UnitState(Enum):
    """Program and drive states of the control unit."""

    DRIVES_OFF = "DRIVES OFF"
    READY = "READY"  # drives on, no program running
    RUNNING = "RUNNING"
    HELD = "HELD"
    PAUSED = "PAUSED"
    ENDED = "ENDED"
    ERROR = "ERROR"
    ESTOP = "E-STOP"


class InjectKind(Enum):
    """Faults an integrator can provoke on the virtual bus (`vrc run --inject`)."""

    DRIVE = "drive"  # the drive faults (EMCY 0x4310 motor over-temperature)
    HEARTBEAT = "heartbeat"  # the node stops its heartbeat
    TPDO = "tpdo"  # one TPDO1 of the node is lost
    NODE = "node"  # the node goes silent
    ESTOP = "estop"  # the emergency stop is pressed (NODE is ignored: give 0)


@dataclass(frozen=True)
class Injection:
    """Provoke ``kind`` on drive ``node`` at simulated time ``at`` (s)."""

    kind: InjectKind
    node: int
    at: float

    @staticmethod
    def parse(text: str) -> Injection:
        """``'drive:3@1.5'`` → Injection(DRIVE, 3, 1.5); raises ValueError naming the problem."""
        try:
            head, at = text.split("@")
            kind, node = head.split(":")
            return Injection(InjectKind(kind.strip().lower()), int(node), float(at))
        except ValueError:
            kinds = "|".join(k.value for k in InjectKind)
            raise ValueError(f"expected {kinds}:NODE@SECONDS, got {text!r}") from None


@dataclass(frozen=True)
class RunOptions:
    """What `vrc run` was asked to do (paths may be None)."""

    program: Path | None = None
    robot: str = DEFAULT_ROBOT
    control: str = "decentralized"
    vars_file: Path | None = None
    io_file: Path | None = None
    cycles: int | None = None
    until: float | None = None
    override: float = 100.0
    realtime: bool = False
    trace: Path | None = None
    can_log: Path | None = None
    interpolation_hz: float = 100.0
    q0: tuple[float, ...] | None = None  # rad; default: the robot file's home_deg
    max_time: float = 3600.0  # s of simulated time: a safety net for programs that never end
    blocked_after: float = 10.0  # s without any possible progress → blocked
    inject: tuple[Injection, ...] = ()
    bus: str = "lockstep"  # or "virtual[:NAME]", "socketcan:CHANNEL" (threaded, real time)
    ud: Path | None = None  # the UD: folder (default: the program's folder)
    bind: str = "127.0.0.1"  # address NETT: servers listen on
    port_offset: int = 0  # added to every TCP port a program names
    programs: tuple[Path, ...] = ()  # more programs loaded beside the main one
    fidelity: str = "full"  # or "ideal": a perfect servo (controller/ideal.py), no bus or drives
    statement_cost_us: float = 20.0  # controller interpreter time per statement (interpreter_time)
    cell: Path | None = None  # work cell file (obstacles, contact surfaces, commanded force)


@dataclass(frozen=True)
class RunSummary:
    """The end-of-run report (`vrc run` prints it; ``--json`` as one object).

    Angles in degrees, distances in mm, torques in N·m, times in s, bus load in %.
    """

    program: str
    robot: str
    control: str
    status: str
    exit_code: int
    message: str
    simulated_s: float
    wall_s: float
    cycle_times_s: tuple[float, ...]
    max_following_error_deg: tuple[float, ...]
    max_tcp_path_error_mm: float
    max_arrival_error_mm: float
    settle_timeouts: int
    peak_torque_nm: tuple[float, ...]
    torque_limit_nm: tuple[float, ...]
    bus_load_percent: float
    bus_cycle_ms: float
    moves: int
    io_changes: int
    trace_rows: int = 0
    fidelity: str = "full"
    task_report: str = ""  # the task-space laws' line (singularities, clearance, contact force)

    def to_json(self) -> str:
        """One JSON object."""
        return json.dumps(asdict(self))

    def to_text(self) -> str:
        """The human-readable summary."""
        control = "ideal (perfect servo)" if self.fidelity == "ideal" else self.control
        lines = [
            f"program {self.program} on {self.robot}, control {control}: "
            f"{self.status} (exit {self.exit_code})",
        ]
        if self.message:
            lines.append(f"  {self.message}")
        ratio = self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf
        lines.append(f"  simulated time      {self.simulated_s:9.3f} s   (wall {self.wall_s:.2f} s,"
                     f" {ratio:.1f}x real time)")
        if self.cycle_times_s:
            times = ", ".join(f"{t:.3f}" for t in self.cycle_times_s)
            lines.append(f"  cycle iterations    {len(self.cycle_times_s)}: {times} s")
        lines.append(f"  moves               {self.moves}    I/O changes {self.io_changes}")
        lines.append(f"  max TCP path error  {self.max_tcp_path_error_mm:9.3f} mm   "
                     f"max error at arrival {self.max_arrival_error_mm:.3f} mm"
                     + (f" ({self.settle_timeouts} settling time-outs)"
                        if self.settle_timeouts else ""))
        if self.task_report:
            lines.append(f"  {self.task_report}")
        lines.append(f"  bus load            {self.bus_load_percent:9.1f} %  "
                     f"(cycle {self.bus_cycle_ms:g} ms)")
        lines.append("  joint   max follow err [deg]   peak torque / limit [N·m]")
        for i, (e, p, lim) in enumerate(zip(self.max_following_error_deg, self.peak_torque_nm,
                                             self.torque_limit_nm, strict=True), 1):
            lines.append(f"  J{i:<5} {e:22.4f}   {p:10.2f} / {lim:<8.2f} ({100 * p / lim:5.1f} %)")
        return "\n".join(lines)


@dataclass
class _Stats:
    n: int
    max_err: np.ndarray = field(init=False)
    peak_tau: np.ndarray = field(init=False)
    max_path_err: float = 0.0

    def __post_init__(self):
        self.max_err = np.zeros(self.n)
        self.peak_tau = np.zeros(self.n)


#: s of bus cycles a block runs at most (the progress shown and the run's limits are checked
#: between blocks)
BLOCK_S = 0.5
#: the fewest cycles worth a block: from 2 cycles on, one ``run_block`` call costs less than
#: ``cycle()`` per cycle (hb's break-even, both laws, session 20: decentralized 2 cycles 335 µs
#: per cycle against 499 one by one, computed torque 267 against 343), so a busy program's
#: 2-3 cycles between its ticks run as a block too
MIN_BLOCK_CYCLES = 2
#: --fidelity ideal: the most cycles a program spinning in a busy loop is looked ahead at once
#: (each a tick: 10 s at 100 Hz; its condition is evaluated at each, ~1 µs)
IDEAL_AHEAD = 1000
#: s: a cycle starting this close before the next interpolation tick's time runs that tick (the
#: float sums of the tick clock and of the cycle clock differ by rounding); one rule for the
#: cycle that runs the tick (:meth:`ControlUnit._begin_cycle`) and for the ticks a block
#: predicts and skips (:func:`_due_ticks`), which must find the same cycles
TICK_DUE_TOL_S = 1e-12


class ControlUnit:
    """One arm, its programs, drives and plant.

    Args:
        options: the run's options (robot, control law, files).
        write: called with each line of WRITE output to LUN_CRT (default: print).
    """

    def __init__(self, options: RunOptions, write: Callable[[str], None] | None = None):
        self.options = options
        self._write = write or (lambda text: print(text, end="", flush=True))
        self.robot = load_robot(options.robot)
        try:
            self.law = ControlLaw.parse(options.control)
        except ValueError as exc:
            raise UsageError(f"--control: {exc}") from None
        if options.fidelity not in ("full", "ideal"):
            raise UsageError(f"--fidelity: full or ideal, got {options.fidelity!r}")
        if options.fidelity == "ideal":
            for given, what in ((options.bus != "lockstep", "--bus"),
                                (options.can_log is not None, "--can-log"),
                                (bool(options.inject), "--inject")):
                if given:
                    raise UsageError(f"{what} needs the bus and drives: not with --fidelity ideal")
        if not options.statement_cost_us > 0:
            raise UsageError(
                f"--statement-cost: must be positive, got {options.statement_cost_us:g}")
        if not 1.0 <= options.override <= 100.0:
            raise UsageError(f"--override: must be within 1..100 %, got {options.override:g}")
        self.scenario = load_scenario(options.io_file) if options.io_file else IoScenario()
        self.cell = self.cell_monitor = None
        if options.cell:  # (the work cell's modules only for a run that has one)
            from vrc.controller.cell import load_cell
            from vrc.controller.cell_monitor import CellMonitor

            self.cell = load_cell(options.cell)
            self.cell_monitor = CellMonitor(self.robot, self.cell)
        self.io = IoImage(on_change=self._io_changed)
        self.io_engine = IoEngine(self.scenario, self.io.set_signal)
        n = self.robot.dof
        q0 = self.robot.home.copy() if options.q0 is None else np.array(options.q0, dtype=float)
        self.q = q0.copy()
        self.qd = np.zeros(n)
        self.q_ref = q0.copy()
        self.tau = np.zeros(n)
        self.plant = self.robot
        if getattr(self.robot, "kinematic_class", "") == "fivebar":
            from vrc.controller.model.fivebar import FiveBarPlant

            # the closed chain: the plant integrates the passive joints alongside (4 kHz)
            self.plant = FiveBarPlant(self.robot, q0, 1.0 / 4000.0)
        self._time_base = 0.0
        self.servo = self._make_servo()
        self.cycle_s = float(self.servo.profile.cycle_s)
        self.time = 0.0
        self.state = UnitState.DRIVES_OFF
        # a perfect servo is where the plan says: the plan itself at each cycle, not the servo
        # side's interpolation between its knots (the cycles the ideal run skips are sampled
        # from the plan too, controller/ideal.py quiet_stretch)
        knots = {} if options.fidelity == "full" else {"knot_period_s": None}
        self.queue = MotionQueue(self.robot, lambda segs, flys: join(self.robot, segs, flys), q0,
                                 **knots)
        self.queue.set_override(options.override / 100.0)
        self.arm = ArmAdapter(self.robot, self.queue, lambda: self.q,
                              lambda number: self.scenario.hand(number).actuation,
                              self._hand_done)
        self.runtime = None
        self.program_name = ""
        self.sources: dict[str, str] = {}
        self.fault: str = ""
        self.error: str = ""
        self.stats = _Stats(n)
        self._tick_s = 1.0 / options.interpolation_hz
        self._next_tick = 0.0
        self._trace = None  # the TraceWriter of --trace
        self._io_mark = 0
        self.cycle_marks: list[float] = []
        self._can_logger = None
        self._arm_ovr = options.override
        self._progress_at = 0.0
        self._wall_start = 0.0
        self._injections = sorted(options.inject, key=lambda j: j.at)
        self.devices = None  # HostDevices once a program is loaded
        # wall-clock pacing (--realtime, or once a socket opens: see devices/wallclock.py)
        self._pacer = Pacer()
        self.program_errors: list = []  # errors of programs that did not stop the run
        self._report = lambda text: print(text, file=sys.stderr, flush=True)
        self._payload_plants: dict[tuple, object] = {}  # (kg, com) -> the arm carrying it
        #: --fidelity ideal: jump over the cycles at which nothing can happen (a live view,
        #: which shows every cycle, turns it off)
        self.skip_quiet_cycles = options.fidelity == "ideal"
        #: full fidelity: the most bus cycles run as one block (:meth:`_run_block`) where
        #: nothing can happen but the motion running on (1: cycle by cycle). Whoever reads the
        #: unit's state between cycles keeps it short (the live view: one interpolation tick)
        self.max_block_cycles = max(1, round(BLOCK_S / self.cycle_s))
        #: fewer cycles than this run one by one (a block call has a cost of its own)
        self.min_block_cycles = MIN_BLOCK_CYCLES
        #: the last block's hold rows (:meth:`_hold_rows`)
        self._hold_cache: tuple | None = None
        #: the tool positions of many cycles at once, to screen a block's path errors
        self._tool_positions = ToolPositions.of(self.robot)
        if self.cell_monitor is not None and self.cell_monitor.contact is not None:
            # the contact force each cycle records is the plant's of that very cycle
            self.max_block_cycles = 1

    # -- building -------------------------------------------------------------------------------
    def _make_servo(self):
        """The servo layer on the configured bus: lock-step (default) or a live interface, or
        the perfect servo of ``--fidelity ideal`` (one cycle per interpolation tick)."""
        if self.options.fidelity == "ideal":
            from vrc.controller.ideal import IdealServo

            return IdealServo(self.robot, plant=self.plant,
                              cycle_s=1.0 / self.options.interpolation_hz)
        if self.options.bus == "lockstep":
            from vrc.controller.numba_start import skip_blas_probe

            skip_blas_probe()  # before the first compiled kernel loads (0.2 s of scipy less)
            from vrc.controller.sim import ServoSim  # here: the drive stack, for full fidelity

            world = self.cell_monitor.contact if self.cell_monitor else None
            compiled = self._compiled_kernels()
            try:
                servo = ServoSim(self.robot, self.law, plant=self.plant, cell=self.cell,
                                 world=world, compiled=compiled)
            except ServoError as exc:
                raise UsageError(f"--control {self.law.value}: {exc}") from None
            if compiled is not False:
                # the compiled drive kernels loaded (numba's cache) now, while the unit is
                # built: start-up, not the run (the drive system would load them at drives on)
                from vrc.drives import kernel

                kernel.warm_up()
            return servo
        if not self.law.is_joint_space or self.cell is not None:
            raise UsageError(f"--bus {self.options.bus}: the work cell and the task-space laws "
                             "run on the lock-step bus only")
        from vrc.controller.live import LiveServo, parse_bus

        try:
            interface, channel = parse_bus(self.options.bus)
        except ValueError as exc:
            raise UsageError(f"--bus: {exc}") from None
        return LiveServo(self.robot, self.law, plant=self.plant, interface=interface,
                         channel=channel)

    @property
    def cycles_per_tick(self) -> int:
        """Bus cycles per interpolation tick (at least 1)."""
        return max(1, round(self._tick_s / self.cycle_s))

    def _compiled_kernels(self) -> bool | None:
        """None: the compiled kernels (from numba's cache, compiled first when missing);
        False: this run's drives and laws on their Python reference path, because the kernels
        are not cached yet and a background process compiles them (controller/kernel_tier.py).
        Decided once per unit."""
        if not hasattr(self, "_kernel_choice"):
            from vrc.controller import kernel_tier
            from vrc.drives import kernel

            first = kernel_tier.compile_first(self.law.value, realtime=self.options.realtime)
            self._kernel_choice = None if first or not kernel.AVAILABLE else False
            # VRC_KERNELS=python chose the Python path itself: nothing compiles, nothing to say
            chosen = kernel_tier.mode_from_env() is kernel_tier.KernelMode.PYTHON
            if self._kernel_choice is False and not chosen:
                print("vrc: the compiled kernels are not in numba's cache yet: this run's drives"
                      " and control law run on their Python reference path (the same results),"
                      " and a background process compiles them for the next runs",
                      file=sys.stderr, flush=True)
        return self._kernel_choice

    def _servo_time(self) -> float:
        """The unit's clock: the servo layer's (restarted with each new bus after drives off,
        a fault or an E-STOP reset) plus the time that had passed before it."""
        now = getattr(self.servo, "now", None)
        t = float(now()) if now is not None else float(self.servo.system.time)
        return self._time_base + t

    def _renew_servo(self) -> None:
        """A fresh bus, drives and master (the old ones closed); the clock keeps running."""
        if self.servo.master is not None:
            self.servo.close()
        self.servo = self._make_servo()

    def drives_on(self) -> None:
        """Boot the bus and drives, configure them over SDO and enable every axis."""
        if self.state is not UnitState.DRIVES_OFF:
            return
        listeners = []
        if self.options.can_log is not None:
            import can

            try:
                self._can_logger = can.Logger(str(self.options.can_log))
            except (OSError, ValueError) as exc:
                raise UsageError(f"--can-log: cannot write {self.options.can_log}: {exc}") from None
            listeners.append(self._can_logger)
        self.servo.listeners.extend(listeners)
        self._time_base = self.time  # a new bus starts its clock at 0: ours keeps running
        try:
            self.servo.start(self.q)
        except ServoError as exc:
            raise UsageError(f"drives: {exc}") from None
        self.time = self._servo_time()
        self._next_tick = self.time
        self.state = UnitState.READY

    def drives_off(self) -> None:
        """Stop any motion and program, disable the power stages (brakes close)."""
        if self.state is UnitState.DRIVES_OFF:
            return
        self.queue.cancel(True)
        for _ in range(int(1.0 / self.cycle_s)):
            if self.queue.idle:
                break
            self.step_cycle()
        self._renew_servo()
        self.state = UnitState.DRIVES_OFF

    def close(self) -> None:
        """Release the buses (idempotent)."""
        self._close_logs()

    def reset(self) -> None:
        """Clear a program error or a drive fault: the program stops, the drives are re-enabled."""
        if self.runtime is not None:
            for name in list(self.runtime.running):
                self.runtime.deactivate(name)
        self.error = ""
        if not self.fault and self.state is not UnitState.DRIVES_OFF:
            self.queue.cancel(True)
            for _ in range(int(2.0 / self.cycle_s)):  # stop on the path, then drop the motion
                if self.queue.idle:
                    break
                self.step_cycle()
        if self.fault:
            self.fault = ""
            self.queue.reset(self.q)
            self._renew_servo()
            self.state = UnitState.DRIVES_OFF
            self.drives_on()
        elif self.state is not UnitState.DRIVES_OFF:
            self.state = UnitState.READY

    def ensure_runtime(self) -> None:
        """A runtime with an empty program, for statements typed on the pendant."""
        if self.runtime is not None:
            return
        from vrc.interpreter.parser import parse
        from vrc.interpreter.runtime import Runtime

        self.runtime = Runtime(self.arm, self.io, budget=self._statement_budget())
        self.runtime.on_write = self._on_write
        self.runtime.on_cycle = self._on_cycle
        self.runtime.load(parse("PROGRAM pendant\nBEGIN\nEND pendant\n", "<pendant>"))
        self.program_name = "pendant"

    def load(self, program: Path, vars_file: Path | None = None) -> None:
        """Parse, check and load a program (and its variable file); activate it."""
        from vrc.controller.devices import HostDevices
        from vrc.controller.programs import load_program

        opts = self.options
        ud = opts.ud if opts.ud is not None else Path(program).parent
        self.devices = HostDevices(ud, opts.bind, opts.port_offset, self._socket_opened,
                                   pacer=self._pacer, now=lambda: self.time)
        self.runtime, self.program_name, self.sources = load_program(
            program, vars_file, self.arm, self.io, self._on_write, self._on_cycle,
            devices=self.devices, others=tuple(opts.programs))
        self.runtime.on_error = self._program_error
        self.sources = self.runtime.sources  # programs loaded later (SYS_CALL) add theirs
        self.runtime.budget = self._statement_budget()

    def _statement_budget(self) -> int:
        """Loop iterations per interpolation tick, from the interpreter's statement cost."""
        from vrc.controller.interpreter_time import statement_budget

        return statement_budget(self._tick_s, self.options.statement_cost_us * 1e-6)

    def start_program(self) -> None:
        """Activate the loaded program."""
        self.runtime.activate(self.program_name)
        self.state = UnitState.RUNNING
        self._progress_at = self.time

    # -- callbacks ------------------------------------------------------------------------------
    def _on_write(self, lun: int, text: str) -> None:
        if lun == 0:
            self._write(text)

    def _socket_opened(self) -> None:
        """A program opened a NETT: socket: its peer lives in wall time, so from now on the
        run is paced to the wall clock (lock-step runs without peers stay as fast as they go)."""
        if not self._pacer.started:
            self._report("vrc: a program opened a socket: the run is now paced to the wall "
                         "clock")

    def _program_error(self, exc) -> None:
        """A program stopped on an error while others run on: report it at once."""
        self.program_errors.append(exc)
        self._report(self.render_error(exc))

    def _sys_state(self) -> int:
        """$SYS_STATE as the programs read it: AUTO; drives off (bit 31) or on; START (26) while
        a program runs and nothing holds it; ALARM (27) after an error or a fault."""
        bits = 1 << (SYS_STATE_AUTO - 1)
        if self.state is UnitState.DRIVES_OFF:
            bits |= 1 << (SYS_STATE_DRIVES_OFF - 1)
        if self.state is UnitState.RUNNING:
            bits |= 1 << (SYS_STATE_START - 1)
        if self.state in (UnitState.ERROR, UnitState.ESTOP) or self.fault:
            bits |= 1 << (SYS_STATE_ALARM - 1)
        return bits

    def _on_cycle(self, program: str) -> None:
        self.cycle_marks.append(self.time)

    def _io_changed(self, signal: Signal, value, t: float) -> None:
        self.io_engine.notify(signal, value, t)
        self._progress_at = self.time

    def _hand_done(self, number: int, action: HandAction) -> None:
        spec = self.scenario.hand(number)
        if action is HandAction.CLOSE and spec.payload > 0:
            key = (spec.payload, tuple(spec.payload_com))
            if key not in self._payload_plants:  # built once: a model costs ~0.5 ms
                self._payload_plants[key] = self.robot.with_payload(*key)
            self.plant = self._payload_plants[key]
        elif action is not HandAction.CLOSE:
            self.plant = self.robot
        self.servo.system.plant.dynamics = self.plant
        state = "closed" if action is HandAction.CLOSE else "open"
        self.io_engine.notify(Signal(PortKind.HAND, number), state, self.time)
        self._progress_at = self.time

    # -- running --------------------------------------------------------------------------------
    def hold(self) -> None:
        """HOLD: decelerate on the path; the program waits at its motion."""
        self.queue.hold()
        if self.state is UnitState.RUNNING:
            self.state = UnitState.HELD

    def resume(self) -> None:
        """START after HOLD."""
        self.queue.start()
        if self.state is UnitState.HELD:
            self.state = UnitState.RUNNING

    def estop(self, source: str = "pendant") -> None:
        """Emergency stop: every axis quick-stops, the program stops; `reset` re-enables."""
        if self.servo.master is None:
            return
        self.servo.master.emergency_stop(source)
        self.fault = f"emergency stop ({source}) at {self.time:.3f} s"
        self.state = UnitState.ESTOP
        self.queue.cancel(True)

    def set_override(self, percent: float) -> None:
        """Pendant override in % (1..100), applied online by time scaling."""
        self._arm_ovr = percent
        self.queue.set_override(percent / 100.0)
        if self.runtime is not None:
            self.runtime.sysvars["$ARM_OVR"] = round(percent)

    def _inject(self, t: float) -> None:
        from vrc.drives.cia402 import EmcyCode

        while self._injections and self._injections[0].at <= t + 1e-12:
            j = self._injections.pop(0)
            system = self.servo.system
            if j.kind is InjectKind.ESTOP:
                self.estop("--inject")
                continue
            if not 1 <= j.node <= self.robot.dof:
                raise UsageError(f"--inject: no drive {j.node} (nodes 1..{self.robot.dof})")
            if j.kind is InjectKind.DRIVE:
                system.inject_fault(j.node, EmcyCode.MOTOR_TEMPERATURE)
            elif j.kind is InjectKind.HEARTBEAT:
                system.stop_heartbeat(j.node)
            elif j.kind is InjectKind.TPDO:
                system.drop_tpdo(j.node, 1, 1)
            else:
                system.kill_node(j.node)

    def step_cycle(self) -> None:
        """Run one bus cycle (and the interpreter tick, when one is due)."""
        self._begin_cycle()
        self._run_cycle()

    def _begin_cycle(self) -> None:
        """What comes before a cycle's bus exchange: the faults to inject, the interpolation
        tick when one is due."""
        t = self.time
        if self._injections:
            self._inject(t)
        if t + TICK_DUE_TOL_S >= self._next_tick:
            self._next_tick += self._tick_s
            self._interpolation_tick(t)

    def _run_cycle(self) -> None:
        """The cycle's reference, bus exchange and recording (after :meth:`_begin_cycle`)."""
        t = self.time
        servo = self.servo
        ref, (ref_cmd, ref_pos) = self.queue.reference(
            self.cycle_s, t, self.q, (servo.command_lead, servo.position_lead))
        # the queue's references are the servo's JointReference in all but name (q, qd, qdd)
        fb, _cmd = servo.cycle(ref_cmd, ref_pos)
        self.q, self.qd = np.array(fb.q), np.array(fb.qd)
        self.tau = np.array(self.servo.system.tau_joint)
        self.time = self._servo_time()
        self._record(t, ref)
        self._check_stopped()

    def _check_stopped(self) -> None:
        """Supervision: the master stopped the drives (a fault) → the unit's error state."""
        stopped = self.servo.master.state in (MasterState.STOPPING, MasterState.STOPPED)
        if stopped and not self.fault:
            self.fault = self.servo.master.fault_report() or "drives stopped"
            self.state = UnitState.ERROR

    def _interpolation_tick(self, t: float) -> None:
        self.io.now = t
        self.io_engine.advance(t)
        self.arm.tick(t)
        rt = self.runtime
        if rt is None or self.state in (UnitState.DRIVES_OFF, UnitState.ERROR, UnitState.ESTOP):
            return
        ovr = rt.sysvars.get("$ARM_OVR", self._arm_ovr)
        if ovr != self._arm_ovr:
            self._arm_ovr = ovr
            self.queue.set_override(max(float(ovr), 1.0) / 100.0)
        before = rt.current_line()
        rt.sys_state = self._sys_state()
        try:
            rt.step(t)
        except Exception as exc:  # PdlError: rendered by the caller
            self.error = exc
            self.state = UnitState.ERROR
            return
        if rt.current_line() != before or not self.queue.idle:
            self._progress_at = t
        if self.state is UnitState.RUNNING and rt.idle and self.queue.idle:
            self.state = UnitState.ENDED

    def _record(self, t: float, ref) -> None:
        self.q_ref = ref.q  # the joint reference of this cycle (read by the 3-D view)
        stats = self.stats
        np.maximum(stats.max_err, np.abs(ref.q - self.q), out=stats.max_err)
        np.maximum(stats.peak_tau, np.abs(self.tau), out=stats.peak_tau)
        self._measure(t, ref.q, self.q, self.qd, self.tau, self.queue.current_trajectory_pose())

    def _measure(self, t: float, ref_q: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 tau: np.ndarray, commanded: np.ndarray | None) -> None:
        """The path error of the cycle at ``t`` (s), its trace row and the work cell's sample:
        reference ``ref_q``, measured ``q``, ``qd``, joint torque ``tau`` (n,), the plan's
        commanded TCP pose (4, 4) (None while no motion runs)."""
        tcp = None
        if commanded is not None:
            tcp = self.robot.fk(q)
            d = commanded[:3, 3] - tcp[:3, 3]
            # |d| as np.linalg.norm computes it (sqrt of d·d), without its dispatch
            stats = self.stats
            stats.max_path_err = max(stats.max_path_err, math.sqrt(float(d.dot(d))))
        if self._trace is not None:
            if tcp is None:
                tcp = self.robot.fk(q)
            changes = self.io.changes_since(self._io_mark)
            self._io_mark = len(self.io.changes)
            a, e, r = matrix_to_zyz(tcp[:3, :3])
            tcp6 = np.array([tcp[0, 3], tcp[1, 3], tcp[2, 3], a, e, r])
            extra = self.cell_monitor.sample(q) if self.cell_monitor else ()
            from vrc.controller.trace import TraceRow

            self._trace.write(TraceRow(t, ref_q, q, qd, tau, tcp6,
                                       _current_line(self.runtime), ";".join(map(str, changes)),
                                       extra))
        elif self.cell_monitor is not None:
            self.cell_monitor.sample(q)

    def run(self, progress: Callable[[float], None] | None = None) -> RunSummary:
        """Run the loaded program to its end (or --cycles / --until); return the summary."""
        opts = self.options
        self._wall_start = time.perf_counter()
        wall0 = self._wall_start
        status, code, message = "ENDED", ExitCode.ENDED, ""
        with contextlib.ExitStack() as stack:
            if opts.trace is not None:
                try:
                    extra = self.cell_monitor.columns if self.cell_monitor else ()
                    from vrc.controller.trace import TraceWriter

                    self._trace = stack.enter_context(
                        TraceWriter(opts.trace, self.robot.dof, extra))
                except OSError as exc:
                    raise UsageError(f"--trace: cannot write {opts.trace}: {exc.strerror}") \
                        from None
            stack.callback(self._close_logs)
            try:
                self.drives_on()
                self.start_program()
                if opts.realtime:
                    self._pacer.start(self.time)
                if opts.realtime or self.devices is not None:
                    # what is loaded now lives for the whole run: keep it out of the garbage
                    # collector's full passes, which otherwise pause a paced run for 100 ms+
                    # (frozen as it is: a collection first would cost a full pass itself)
                    gc.freeze()
                skip = (self.skip_quiet_cycles and opts.trace is None and not opts.realtime)
                blocks = (self.max_block_cycles > 1 and not opts.realtime
                          and opts.bus == "lockstep" and opts.fidelity == "full"
                          and hasattr(self.servo, "run_block"))  # (a live bus paces cycles)
                while True:
                    if blocks and not self._pacer.started:
                        self._begin_cycle()  # (a block may start at a tick's cycle)
                        if not self._advance_block():
                            self._run_cycle()
                    else:
                        self.step_cycle()
                    if progress is not None:
                        progress(self.time)
                    if self._pacer.started:
                        self._pacer.pace(self.time)
                    if self.state in (UnitState.ERROR, UnitState.ESTOP):
                        if self.fault:
                            self._finish_controlled_stop()
                        break
                    if self.state is UnitState.ENDED:
                        break
                    if opts.cycles is not None and len(self.cycle_marks) >= opts.cycles + 1:
                        status, message = "STOPPED", f"{opts.cycles} cycle(s) completed"
                        break
                    if opts.until is not None and self.time >= opts.until:
                        status, message = "STOPPED", f"--until {opts.until:g} s reached"
                        break
                    if self.time >= opts.max_time:
                        status, message = "STOPPED", f"simulated-time limit {opts.max_time:g} s"
                        break
                    if (self.time - self._progress_at > opts.blocked_after and self._stalled()
                            and self._waits_for_outside()):
                        status, code = "BLOCKED", ExitCode.PROGRAM_ERROR
                        message = (f"program blocked for {opts.blocked_after:g} s with nothing "
                                   f"left that could change: {self._wait_description()}")
                        break
                    if skip and not self._pacer.started:
                        self._skip_quiet_cycles()
            except KeyboardInterrupt:
                status, message = "INTERRUPTED", "interrupted by the user"
            if self.fault:
                status, code = "FAULT", ExitCode.FAULT
                message = f"fault: {self.fault}"
            elif self.error:
                status, code = "ERROR", ExitCode.PROGRAM_ERROR
                message = self.render_error(self.error)
        if self.program_errors and code is ExitCode.ENDED:
            n = len(self.program_errors)
            message = "; ".join(m for m in (message, f"{n} program error(s) reported above")
                                if m)
            if status == "ENDED":
                status, code = "ERROR", ExitCode.PROGRAM_ERROR
        report = getattr(self.servo, "timing_report", None)
        if report is not None:
            message = "; ".join(m for m in (message, report()) if m)
        return self._summary(status, code, message, time.perf_counter() - wall0)

    def _quiet_horizon(self, injections: bool = False, ticks: bool = False,
                       need: tuple[float, float] | None = None, ahead: int = 0,
                       begun: bool = False) -> float:
        """The earliest virtual time [s] at which anything can happen besides the motion
        running on (a program wakes, an input or a hand changes, a run limit), or -inf.
        ``injections``: a fault still to inject is one more such time (else: -inf while any
        is left). ``ticks``: what only an interpolation tick can act on (a program that runs,
        a new override, the run's end) makes the next tick the horizon (else: -inf).
        ``need``: (t, least): a horizon h with ``not h - t - 1e-6 > least`` is of no use to
        the caller (:meth:`_advance_block`): -inf at once when the programs' wake time is
        such (the other limits could only make it earlier, and the test is monotone in h).
        ``ahead``: how many coming cycles the caller could use: programs spinning in fused
        busy loops (``Runtime.spin_until``) are quiet up to the first of their ticks in them
        at which a loop may do anything else than count (0: such a program acts at its next
        tick); ``begun``: the present cycle's tick is behind (:meth:`_begin_cycle` has run)."""
        rt, opts = self.runtime, self.options
        if (self.state is not UnitState.RUNNING or rt is None
                or (self._injections and not injections)
                or self.fault or (self.devices is not None and self.devices.has_sockets)):
            return -math.inf
        busy = ((rt.sysvars.get("$ARM_OVR", self._arm_ovr) != self._arm_ovr)  # a new override
                or (rt.idle and self.queue.idle))  # the next tick ends the run
        wake = None if busy else rt.quiet_until()
        if wake is None and not busy and ahead > 1:
            wake = rt.spin_until(lambda: self._coming_ticks(ahead, begun))
        if wake is None:  # the programs act at the next tick
            if not ticks:
                return -math.inf
            wake = self._next_tick
        if need is not None and not wake - need[0] - 1e-6 > need[1]:
            return -math.inf  # (a busy program: its next tick is too close for a block)
        limits = [wake, opts.max_time]
        if wake == math.inf:
            # the run is found blocked only where every program waits for the outside world
            # (``_waits_for_outside``): not before a known wake time (a DELAY, a spinning loop,
            # the next tick), which nothing but this horizon's other limits can bring nearer
            limits.append(self._progress_at + opts.blocked_after)
        if self._injections:
            limits.append(self._injections[0].at)
        if opts.until is not None:
            limits.append(opts.until)
        due = self.io_engine.next_due
        if due is not None:
            limits.append(due)
        limits.extend(h.done_at for h in self.arm.pending_actuations)
        return min(limits)

    def _cycle_starts(self, k: int) -> list[float] | None:
        """The start times [s] of the next ``k`` cycles (the present one first), the floats the
        servo's clock will give them (a count of periods times the period, as it counts), or
        None when the servo cannot say them ahead."""
        servo = self.servo
        times = getattr(servo, "cycle_times", None) or getattr(servo.system, "cycle_times", None)
        if times is None or k < 2:
            return None
        base = self._time_base
        starts = [base + x for x in times(k - 1).tolist()]
        if starts[0] != self.time or abs(starts[1] - starts[0] - self.cycle_s) > 1e-9:
            return None  # (a clock of another period than the unit's cycle: not this one)
        return starts

    def _coming_ticks(self, k: int, begun: bool) -> tuple[list[float], float] | None:
        """The interpolation ticks due in the next ``k - 1`` cycles, the present one first
        (``begun``: from the one after it: its tick is decided), as :meth:`_begin_cycle` will
        find them (times [s]), and the start of the cycle after them, up to which the list is
        complete; None when not known ahead."""
        starts = self._cycle_starts(k)
        if starts is None:
            return None
        times, _next = _due_ticks(starts[1 if begun else 0:-1], self._next_tick, self._tick_s)
        return times, starts[-1]

    def _advance_block(self) -> bool:
        """Full fidelity: run the coming bus cycles as one block in one servo call
        (``ServoSim.run_block``) when nothing can happen in them but the motion running on;
        False (nothing run) when the next cycle is not such a cycle. The first cycle's
        :meth:`_begin_cycle` has run (its tick, if one was due, is behind it).

        The block ends with the last cycle that starts before the quiet horizon
        (:meth:`_quiet_horizon`: a program waking, an input or hand change, an injection, a
        run limit), and the motion
        queue cuts it before a motion starts, blends or ends (:meth:`MotionQueue.plan_block`);
        within it the programs only wait, so the interpolation ticks that fall in it have
        nothing to do but their clocks. Everything the cycles record (the statistics, the path
        error against the exact plan, the trace rows) is recorded per cycle from the block's
        rows, as :meth:`step_cycle` records it; a fault ends the block at its cycle."""
        tick = self.cycle_s
        t = self.time
        # the cycles that start before the horizon (by more than the float error of their
        # start times): their ticks are quiet, and a limit checked after a cycle (--until,
        # the blocked time) is reached at the block's last cycle at the earliest
        least = tick * (self.min_block_cycles - 1)  # the span a block needs at least
        horizon = self._quiet_horizon(injections=True, ticks=True, need=(t, least),
                                      ahead=self.max_block_cycles + 1, begun=True)
        span = horizon - t - 1e-6
        if not span > least:
            return False
        cycles = min(int(span / tick) + 1, self.max_block_cycles)
        fewest = max(2, self.min_block_cycles)
        if cycles < fewest:
            return False
        servo, queue = self.servo, self.queue
        plan = queue.plan_block(tick, cycles, (servo.command_lead, servo.position_lead))
        if plan is None or plan.count < fewest:
            return False
        from vrc.controller.sim import JointBlock

        k = plan.count
        if plan.chain is None:  # the hold position at rest, now and ahead
            now_q, zero = self._hold_rows(queue.hold_q, k)
            ref_cmd, ref_pos = JointBlock(now_q, zero, zero), now_q
        else:
            now_q = plan.q[:, 0]
            ref_cmd = JointBlock(np.ascontiguousarray(plan.q[:, 1]),
                                 np.ascontiguousarray(plan.qd[:, 1]),
                                 np.ascontiguousarray(plan.qdd[:, 1]))
            ref_pos = np.ascontiguousarray(plan.q[:, 2])
        out = servo.run_block(ref_cmd, ref_pos)
        done = out.cycles
        base = self._time_base
        starts = [t, *(base + x for x in out.time[:done - 1].tolist())]  # each cycle's time
        queue.commit_block(plan, done, starts[-1])
        self._quiet_ticks(starts)
        q, qd, tau = out.q, out.qd, out.tau_joint
        stats = self.stats
        np.maximum(stats.max_err, np.abs(now_q[:done] - q).max(axis=0), out=stats.max_err)
        np.maximum(stats.peak_tau, np.abs(tau).max(axis=0), out=stats.peak_tau)
        fk = self.robot.fk
        screen = self._tool_positions if self._trace is None and done >= SCREEN_MIN else None
        if plan.chain is not None and screen is not None:
            # the path error's largest without Pinocchio at every cycle (controller.path_error)
            pose = plan.pose
            cmd = pose[:done, :3, 3] if pose is not None else screen(now_q[:done])
            d = cmd - screen(q)
            distance = np.sqrt((d * d).sum(axis=1))

            def exact(j: int) -> float:  # what _measure finds at cycle j
                commanded = pose[j] if pose is not None else fk(now_q[j])
                e = commanded[:3, 3] - fk(q[j])[:3, 3]
                return math.sqrt(float(e.dot(e)))

            stats.max_path_err, ok = block_max_error(stats.max_path_err, distance, exact)
            if not ok:
                self._tool_positions = None
            if self.cell_monitor is not None:
                for j in range(done):
                    self.cell_monitor.sample(q[j])
        elif plan.chain is not None or self._trace is not None or self.cell_monitor is not None:
            for j in range(done):
                commanded = None
                if plan.chain is not None:
                    commanded = plan.pose[j] if plan.pose is not None else fk(now_q[j])
                self._measure(starts[j], now_q[j], q[j], qd[j], tau[j], commanded)
        self.q_ref = now_q[done - 1]
        self.q, self.qd, self.tau = q[done - 1].copy(), qd[done - 1].copy(), tau[done - 1].copy()
        self.time = self._servo_time()
        self._check_stopped()
        return True

    def _hold_rows(self, hold_q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(k, n) rows of the hold position ``hold_q`` (n,) rad and (k, n) zeros, read-only:
        the same arrays again while the hold position and ``k`` stay (a busy program's
        short blocks at rest, one per tick)."""
        cached = self._hold_cache
        if (cached is not None and cached[0] is hold_q and cached[1] == k
                and np.array_equal(cached[2], hold_q)):
            return cached[3], cached[4]
        rows = np.broadcast_to(hold_q, (k, len(hold_q)))
        zero = np.zeros_like(rows)
        zero.flags.writeable = False
        self._hold_cache = (hold_q, k, hold_q.copy(), rows, zero)
        return rows, zero

    def _quiet_ticks(self, starts: list[float]) -> None:
        """The interpolation ticks due at the cycles starting at ``starts`` (s) of a block, but
        its first (whose tick :meth:`_begin_cycle` decided: with ticks shorter than cycles, the
        tick clock lags and would find it due again): the I/O, the hands and the programs have
        nothing to do at them (the block ends before anything can happen) but count in the loops
        they spin in (``Runtime.skip_ticks``), so only the tick clock, the clocks they read and
        those counters move on."""
        times, self._next_tick = _due_ticks(starts[1:], self._next_tick, self._tick_s)
        if not times:
            return
        self._skipped_ticks(times)
        last = times[-1]
        self.io.now = last
        self.arm.tick(last)  # no hand is due before the horizon: its clock only
        if not self.queue.idle:
            self._progress_at = last

    def _skipped_ticks(self, times: list[float]) -> None:
        """The runtime's part of the ticks at ``times`` (s) run through without stepping: the
        spinning loops' counters, the clock (``Runtime.skip_ticks``); a tick it finds not quiet
        after all (not expected: the horizon came from the same ticks) is stepped late rather
        than lost."""
        rt = self.runtime
        done = rt.skip_ticks(times)
        for t in times[done:]:
            self._interpolation_tick(t)

    def _skip_quiet_cycles(self) -> None:
        """--fidelity ideal: run the cycles before the next instant something can happen as
        one step. Within them the programs only wait (the runtime says until when), no input or
        hand changes, and the motion runs on its plan at a steady path rate without a state
        change (a motion starting, blending or ending: the next one is the horizon too), so each
        cycle would only sample the plan: the skipped cycles' references are sampled at once
        for the run's figures (peak torque, path error; :func:`controller.ideal.quiet_stretch`)
        and the clocks jump. Cycles near any event still run one by one, so the event happens
        at the cycle it would have."""
        tick = self.cycle_s
        horizon = self._quiet_horizon(ahead=IDEAL_AHEAD)
        t = self.time  # the time of the next cycle
        # the cycles strictly before the horizon's cycle by a whole cycle or more
        cycles = int((horizon - t) / tick) if horizon > t else 0
        queue = self.queue
        trajectory = None
        if cycles >= 2 and not queue.idle:
            clock = queue.clock
            plans = queue.planned()
            running = []  # the motions not ended yet: the newest ones (they end in order)
            for e in reversed(queue.queued()):  # (the older motions have all ended)
                if e.state in (EntryState.DONE, EntryState.CANCELLED):
                    break
                running.append(e)
            running.reverse()
            steady = (not clock.held and clock.rate > 0.0
                      and abs(clock.target - clock.rate) < 1e-12 and clock.rate_dot == 0.0)
            if not steady or not running or running[0].state is not EntryState.RUNNING:
                return  # starting, settling (ends on a measurement) or slewing: cycle by cycle
            trajectory = plans[0]
            # path times at which an entry starts or ends, or the plan ends (settling)
            marks = [trajectory.duration, *(e.t_start for e in running),
                     *(e.t_end for e in running)]
            ahead = min((m for m in marks if m > clock.tau), default=clock.tau) - clock.tau
            # the last skipped cycle's path time stays a whole cycle short of the mark
            cycles = min(cycles, int(ahead / (clock.rate * tick)) - 1)
        if cycles < 2:
            return
        from vrc.controller.ideal import quiet_stretch

        last = t + (cycles - 1) * tick
        if trajectory is not None:
            clock = queue.clock
            rate = clock.rate
            # the path clock steps as the cycles would step it (the same float sums: an entry
            # whose start falls on a cycle starts at that cycle in both runs); the last step is
            # the reference call below
            taus = _steady_taus(clock, tick, cycles - 1)
            taus = np.array([*taus, clock.tau + rate * tick])
            peak, path_err = quiet_stretch(self.servo.system.plant.dynamics, self.robot,
                                           trajectory, taus, rate)
            np.maximum(self.stats.peak_tau, peak, out=self.stats.peak_tau)
            self.stats.max_path_err = max(self.stats.max_path_err, path_err)
            self._progress_at = last
        starts = self._cycle_starts(cycles + 1)
        if starts is None:
            for _ in range(cycles):  # the same float sums as cycle by cycle (it decides the tick)
                self._next_tick += self._tick_s
        else:  # (the ticks' own times too: a spinning loop's counters count them)
            times, self._next_tick = _due_ticks(starts[:-1], self._next_tick, self._tick_s)
            if times:
                self._skipped_ticks(times)
        self.io.now = last
        self.arm.tick(last)
        ref, (ref_cmd, ref_pos) = queue.reference(tick, last, self.q, (0.0, 0.0))
        fb, _cmd = self.servo.cycle(JointReference(ref_cmd.q, ref_cmd.qd, ref_cmd.qdd),
                                    JointReference(ref_pos.q, ref_pos.qd, ref_pos.qdd), cycles)
        self.q, self.qd = np.array(fb.q), np.array(fb.qd)
        self.tau = np.array(self.servo.system.tau_joint)
        self.time = self._servo_time()
        self._record(last, ref)

    def _finish_controlled_stop(self, limit_s: float = 1.0) -> None:
        """After a fault the master has commanded a quick stop: keep the bus and the plant
        running (and tracing) until every axis is stopped, so the arm's stop is recorded."""
        end = self.time + limit_s
        while self.servo.master.state is not MasterState.STOPPED and self.time < end:
            self.step_cycle()

    def _stalled(self) -> bool:
        if self.devices is not None and self.devices.has_sockets:
            return False  # a peer may still connect or send
        return (self.queue.idle and self.io_engine.next_due is None
                and not self.arm.pending_actuations)

    def _waits_for_outside(self) -> bool:
        """Every program waits on something only the outside world can end (a motion, a hand,
        an input): not one computing on (a polling loop: its slice ends each tick), nor waiting
        for a time (DELAY), nor sampling an enabled condition — those go on by themselves."""
        rt = self.runtime
        return rt is None or rt.quiet_until() == math.inf

    def _wait_description(self) -> str:
        line = _current_line(self.runtime)
        return f"{self.program_name} line {line}" if line else self.program_name

    def render_error(self, exc) -> str:
        """`file:line:col: error: …` with the source line and a caret (PdlError)."""
        from vrc.interpreter.errors import PdlError, render

        if isinstance(exc, PdlError):
            span = getattr(exc, "span", None)
            source = self.sources.get(getattr(span, "file", ""), None)
            return render(exc, source)
        return f"error: {exc}"

    def _close_logs(self) -> None:
        # the bus first: closing it delivers the last frames to the logger, then the log
        if self.servo.master is not None:
            self.servo.close()
        if self.devices is not None:
            self.devices.shutdown()
        if self._can_logger is not None:
            self._can_logger.stop()
            self._can_logger = None

    def _summary(self, status: str, code: ExitCode, message: str, wall: float) -> RunSummary:
        cycles = np.diff(self.cycle_marks) if len(self.cycle_marks) > 1 else np.array([])
        hub = self.servo.system.hub if self.servo.system is not None else None
        done = [e for e in self.queue.entries() if not math.isnan(e.arrival_error)]
        cartesian = [e.arrival_error for e in done if e.term.type not in JOINT_TOLERANCE]
        load = 100.0 * float(getattr(hub, "max_load", 0.0)) if hub is not None else 0.0
        return RunSummary(
            program=self.program_name, robot=self.robot.name, control=str(self.law.value),
            status=status, exit_code=int(code), message=message,
            simulated_s=round(self.time, 6), wall_s=round(wall, 3),
            cycle_times_s=tuple(round(float(c), 4) for c in cycles),
            max_following_error_deg=tuple(round(float(v), 5)
                                          for v in np.degrees(self.stats.max_err)),
            max_tcp_path_error_mm=round(1e3 * self.stats.max_path_err, 4),
            max_arrival_error_mm=round(1e3 * max(cartesian, default=0.0), 4),
            settle_timeouts=sum(e.settle_timed_out for e in done),
            peak_torque_nm=tuple(round(float(v), 3) for v in self.stats.peak_tau),
            torque_limit_nm=tuple(round(float(v), 3) for v in self.robot.tau_peak),
            bus_load_percent=round(load, 2), bus_cycle_ms=self.cycle_s * 1e3,
            moves=len(self.arm.requests), io_changes=len(self.io.changes),
            trace_rows=self._trace.rows if self._trace is not None else 0,
            fidelity=self.options.fidelity,
            task_report=self._task_report(),
        )

    def _task_report(self) -> str:
        parts = []
        report = getattr(getattr(self.servo, "servo", None), "report", None)
        if report is not None:
            parts.append(report.describe())
        if self.cell_monitor is not None:
            parts.append(self.cell_monitor.describe())
        drift = getattr(self.plant, "max_drift", None)
        if drift is not None:
            parts.append(f"plant: loop-closure drift max {drift * 1e6:.2f} um")
        return "; ".join(p for p in parts if p)


def _steady_taus(clock, dt: float, count: int) -> list[float]:
    """The path times after each of ``count`` steps of ``dt`` s of a steady path clock (not
    held, the rate at its target, no slew: the caller checked), the clock advanced by them:
    the floats ``clock.advance`` gives step by step (its first step sets the rate to the
    target; each then adds the same 0.5·(r + r)·dt), summed in order by one accumulate."""
    if count <= 0:
        return []
    first = clock.advance(dt).tau
    if count == 1:
        return [first]
    inc = 0.5 * (clock.rate + clock.rate) * dt  # PathClock.advance's trapezoid at rate_dot 0
    taus = np.add.accumulate(np.array([first, *([inc] * (count - 1))])).tolist()
    clock.tau = taus[-1]  # where count single steps would have left it (rate, rate_dot as is)
    return taus


def _due_ticks(starts: list[float], next_tick: float, tick_s: float
               ) -> tuple[list[float], float]:
    """The interpolation ticks due at the cycles starting at ``starts`` (s, ascending), at most
    one per cycle as :meth:`ControlUnit._begin_cycle` finds them (a cycle whose start is within
    :data:`TICK_DUE_TOL_S` of the next tick or past it), with the next tick due at ``next_tick``
    (s) and one every ``tick_s`` (s): their times and the next tick due after them."""
    times = []
    k = 0
    while True:  # tick by tick: the same float sums as cycle by cycle (they decide them)
        # the first cycle at whose start the next tick is due (t + tolerance >= next tick)
        k = max(bisect.bisect_left(starts, next_tick - TICK_DUE_TOL_S, k) - 1, k)
        while k < len(starts) and not starts[k] + TICK_DUE_TOL_S >= next_tick:
            k += 1  # (from one cycle before: the cycle's own test decides, not rounding)
        if k == len(starts):
            return times, next_tick
        next_tick += tick_s
        times.append(starts[k])
        k += 1


def _current_line(rt) -> int:
    """The line the first active program is at (0 without a runtime)."""
    return 0 if rt is None else rt.current_line()

