"""Lock-step composition of the servo layer: robot model → law → CANopen master → lock-step bus →
emulated CiA 402 drives → plant, all on one virtual clock.

One cycle (DESIGN.md "Time", drives/API.md §3): SYNC → drives latch last cycle's RPDOs and send
TPDOs → the master decodes them, the law computes, the master sends RPDOs → drives and plant
advance one period. A set-point computed at SYNC k acts from SYNC k+1, and a CSP target is
reached one period later still (the drive interpolates towards it over 0x60C2), so the reference
is sampled ahead by those known latencies (``position_lead``, ``command_lead``).

>>> sim = ServoSim(load_robot("puma560"), ControlLaw.COMPUTED_TORQUE)   # doctest: +SKIP
>>> run = sim.run(exercise_trajectory(...))                               # doctest: +SKIP
>>> run.stats.max_all                                                     # doctest: +SKIP
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from vrc.controller.master.master import CanopenMaster
from vrc.controller.master.profile import BusProfile
from vrc.controller.master.state import CycleFeedback, MasterConfig, MasterState
from vrc.controller.master.supervision import Fault
from vrc.controller.servo.block import run_steady_block
from vrc.controller.servo.delay import predict_state
from vrc.controller.servo.errors import ServoError
from vrc.controller.servo.knots import KNOT_PERIOD_S, Knots
from vrc.controller.servo.laws import (
    ControlLaw,
    JointReference,
    ServoCommand,
    ServoLaw,
    SetpointKind,
    make_law,
)
from vrc.controller.servo.metrics import ErrorStats
from vrc.drives import AxisParams, DriveSystem, LockstepBus

_channels = itertools.count()

def axis_params(robot: object, **overrides: object) -> list[AxisParams]:
    """One :class:`drives.AxisParams` per joint from a robot model (motor side values)."""
    g = robot.gains
    params = []
    for i in range(robot.dof):
        gear = float(robot.gear_ratio[i])
        params.append(AxisParams(
            gear_ratio=gear,
            encoder_counts=int(robot.encoder_counts[i]),
            rated_torque=float(robot.tau_rated[i]) / gear,
            peak_torque=float(robot.tau_peak[i]) / gear,
            pos_kp=float(g.pos_kp[i]),
            vel_kp=float(g.vel_kp[i]),
            vel_ki=float(g.vel_ki[i]),
            q_min=float(robot.q_min[i]),
            q_max=float(robot.q_max[i]),
            # Headroom over the joint limit so the speed limit never shapes a tracking test.
            max_motor_speed=1.5 * float(robot.qd_max[i]) * gear,
            **overrides,
        ))
    return params


@dataclass(frozen=True)
class ServoRun:
    """Trace of one run, one row per bus cycle while the motion ran.

    ``t`` (k,) s from the start of the motion; ``q_ref``, ``q``, ``qd`` (k, n) rad, rad/s (reference
    at the sample instant and measured by the TPDOs); ``tau`` (k, n) N·m commanded (torque laws) or
    torque offset (feed-forward); ``compute_s`` (k,) wall s the controller spent per cycle
    (decode + law + encode + send); ``wall_s`` wall time of the whole motion loop.
    """

    law: ControlLaw
    profile: BusProfile
    t: np.ndarray
    q_ref: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    compute_s: np.ndarray
    wall_s: float
    faults: tuple[Fault, ...] = ()
    final_state: MasterState = MasterState.RUNNING
    bus_load: float = 0.0
    #: per-cycle values of the sim's ``probes`` (name → (k, …) array)
    extra: dict = field(default_factory=dict)
    #: CPU s the running thread spent in the motion loop (on a shared host the wall time also
    #: holds the time other processes had the core)
    cpu_s: float = 0.0

    @property
    def error(self) -> np.ndarray:
        """(k, n) rad: q_ref − q."""
        return self.q_ref - self.q

    @property
    def stats(self) -> ErrorStats:
        """RMS and max |e| per joint."""
        return ErrorStats.of(self.error)

    @property
    def simulated_s(self) -> float:
        """Simulated seconds of motion."""
        return float(len(self.t) * self.profile.cycle_s)

    @property
    def realtime_factor(self) -> float:
        """Simulated s per wall s of the lock-step loop (drives, plant, bus and controller)."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf

    @property
    def cpu_realtime_factor(self) -> float:
        """Simulated s per CPU s of the same loop (what :attr:`realtime_factor` is on a core
        of one's own)."""
        return self.simulated_s / self.cpu_s if self.cpu_s > 0 else math.inf


@dataclass(frozen=True)
class JointBlock:
    """The references of ``k`` consecutive bus cycles: ``q`` rad, ``qd`` rad/s, ``qdd`` rad/s²,
    each (k, n); row ``j`` is what :meth:`ServoSim.cycle` would get as a
    :class:`JointReference` at the block's ``j``-th cycle."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    def __len__(self) -> int:
        return len(self.q)

    def row(self, j: int) -> JointReference:
        """Cycle ``j``'s reference."""
        return JointReference(self.q[j], self.qd[j], self.qdd[j])


@dataclass(frozen=True)
class ServoBlock:
    """What :meth:`ServoSim.run_block` did: ``cycles`` bus cycles run (the first ones of the
    block; fewer than asked when it stopped early), and per cycle run, rows (cycles, n): the
    feedback ``q`` rad and ``qd`` rad/s the master decoded (``CycleFeedback.q``/``.qd``), the
    commanded torque ``tau`` N·m (``ServoCommand.torque``) and the plant's joint torque
    ``tau_joint`` N·m after the cycle (``DriveSystem.tau_joint``); ``time`` (cycles,) s the drive
    system's clock after each cycle."""

    cycles: int
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    tau_joint: np.ndarray
    time: np.ndarray


@dataclass
class ServoSim:
    """A robot arm under ``law``: drives + plant (``plant``, default the robot itself) on a
    lock-step bus, commanded by a :class:`CanopenMaster` with the controller's ``model`` (default
    the robot; pass ``robot.perturbed(1.2)`` for model error).

    ``q0`` (n,) rad is the initial plant state (default: the reference's start, given to
    :meth:`run`). ``gains`` overrides ``robot.gains`` for the torque laws.
    """

    robot: object
    law: ControlLaw
    plant: object | None = None
    model: object | None = None
    profile: BusProfile | None = None
    inner_rate_hz: float = 4000.0
    gains: object | None = None
    params: list[AxisParams] | None = None
    master_overrides: dict = field(default_factory=dict)
    servo: ServoLaw | None = None
    #: called for every frame on the bus from the first boot-up on (e.g. a ``can.Logger``)
    listeners: list = field(default_factory=list)
    #: drive loops and plant in compiled code (None: when numba is installed; False: the
    #: pure-Python reference)
    compiled: bool | None = None
    #: the work cell (obstacles, contact surfaces, commanded force) of the task-space laws
    cell: object | None = None
    #: a world acting on the plant (``drives.plant.ExternalForce``, e.g. the cell's contact)
    world: object | None = None
    #: name → callable() sampled after each cycle's feedback into ``ServoRun.extra``
    probes: dict = field(default_factory=dict)
    #: s between the knots at which :meth:`run` samples the reference (DESIGN.md: 100 Hz);
    #: the set-points of each bus cycle are interpolated between them (controller.servo.knots).
    #: None: sample the reference at every bus cycle. The error figures stay measured against
    #: the exact reference.
    knot_period_s: float | None = KNOT_PERIOD_S
    #: :meth:`run_block` runs stretches of steady cycles in one compiled call (False: always
    #: cycle by cycle, :meth:`run_block_reference`)
    block_path: bool = True

    def __post_init__(self) -> None:
        self.law = ControlLaw.parse(self.law) if isinstance(self.law, str) else self.law
        self.profile = self.profile or BusProfile.default_for(self.law)
        self.model = self.model if self.model is not None else self.robot
        self.plant = self.plant if self.plant is not None else self.robot
        self.params = self.params if self.params is not None else axis_params(self.robot)
        if self.servo is None:
            # (compiled=False: the laws' Pinocchio reference path too, nothing compiled)
            self.servo = make_law(self.law, self.model, self.gains or self.robot.gains,
                                  cell=self.cell,
                                  compiled=False if self.compiled is False else None)
        self._position_law = self.law.setpoint is SetpointKind.POSITION
        self.system: DriveSystem | None = None
        self.master: CanopenMaster | None = None
        self.block_compute_s = 0.0  # s, the controller's wall time in run_block
        #: the last run_block's stretches: (cycles, controller wall s), compiled or one cycle
        self.block_costs: list[tuple[int, float]] = []

    # ------------------------------------------------------------------ building

    @functools.cached_property
    def position_lead(self) -> float:
        """s: a CSP target sent at SYNC k is the demand position at SYNC k+2."""
        return 2.0 * self.profile.cycle_s

    @functools.cached_property
    def command_lead(self) -> float:
        """s: a set-point sent at SYNC k is held over [k+1, k+2] (sample at its middle), and a
        torque set-point passes the drive's first-order torque loop (a lag of its time constant)."""
        lag = 0.0
        if self.law.setpoint is SetpointKind.TORQUE:
            lag = float(np.mean([p.torque_time_constant for p in self.params]))
        return 1.5 * self.profile.cycle_s + lag

    def start(self, q0: np.ndarray) -> None:
        """Build bus, drives, plant and master; boot, configure and enable every axis at ``q0``."""
        channel = f"servo-sim-{next(_channels)}"
        drive_bus = LockstepBus(channel=channel)
        master_bus = LockstepBus(channel=channel)
        drive_bus.hub.configure_timing(self.profile.timing)
        for listener in self.listeners:
            drive_bus.hub.add_listener(listener)
        n = self.robot.dof
        self.system = DriveSystem(
            drive_bus, self.params, dynamics=self.plant, q0=np.asarray(q0, float),
            inner_rate_hz=self.inner_rate_hz, can_fd=self.profile.fd, compiled=self.compiled,
        )
        if self.world is not None:
            self.system.plant.set_external_force(self.world)
            if hasattr(self.servo, "sensor"):  # the world's force sensor feeds the law
                self.servo.sensor = self.world
        config = MasterConfig(
            node_ids=tuple(range(1, n + 1)),
            torque_mode=self.law.setpoint is SetpointKind.TORQUE,
            feedforward=self.law is ControlLaw.FEEDFORWARD,
            fd=self.profile.fd,
            cycle_s=self.profile.cycle_s,
            **self.master_overrides,
        )
        hub = drive_bus.hub
        self.master = CanopenMaster(master_bus, self.params, config, clock=lambda: hub.time)
        self.master.attach_drives(self.system)  # PDO values directly while no one else looks
        self.system.power_on()
        self.master.boot()
        self.master.configure()
        # Let the configuration's SDO burst clear the bus before the cyclic exchange starts.
        while self.system.time < self.master.bus_idle_at:
            self.system.advance(self.profile.cycle_s)
        self.master.enable()
        hold = JointReference(np.asarray(q0, float), np.zeros(n), np.zeros(n))
        for _ in range(50):
            self.cycle(hold, hold)
            if self.master.state is not MasterState.ENABLING and not self.master.heartbeats_pending:
                break
        if self.master.state is not MasterState.RUNNING:
            raise ServoError(f"drives did not enable: {self.master.fault_report() or 'timeout'}")

    def command_for(
        self, fb: CycleFeedback, ref_cmd: JointReference, target: np.ndarray
    ) -> ServoCommand:
        """The law's set-points from feedback ``fb``: ``ref_cmd`` is the reference at
        t + :attr:`command_lead`, ``target`` (n,) rad the position at t + :attr:`position_lead`.
        Torque laws see the state extrapolated over the same lead (:func:`predict_state`)."""
        if self._position_law:
            cmd = self.servo.update(ref_cmd, fb.joint)
            return ServoCommand(cmd.kind, target, cmd.velocity_offset, cmd.torque)
        # (update_ahead: predict_state then update; a compiled law does both in one call)
        ahead = getattr(self.servo, "update_ahead", None)
        if ahead is None:  # a law object of one's own with update() only
            return self.servo.update(ref_cmd, predict_state(fb.joint, self.command_lead,
                                                            ref_cmd.qdd))
        return ahead(ref_cmd, fb.joint, self.command_lead)

    def cycle(
        self, ref_cmd: JointReference, ref_pos: JointReference
    ) -> tuple[CycleFeedback, ServoCommand]:
        """One whole bus cycle (SYNC, feedback, law, RPDOs, drives and plant advance one
        period); returns the feedback and the command sent."""
        master = self.master
        master.sync()
        fb = master.feedback()
        cmd = self.command_for(fb, ref_cmd, ref_pos.q)
        master.command(cmd)
        self.system.advance(self.profile.cycle_s)
        return fb, cmd

    def run_block(self, ref_cmd: JointBlock, ref_pos: np.ndarray) -> ServoBlock:
        """Run up to ``len(ref_cmd)`` whole bus cycles, cycle ``j`` with the command reference
        ``ref_cmd.row(j)`` and the CSP target ``ref_pos[j]`` ((k, n) rad): the same as that many
        :meth:`cycle` calls, ending early after the first cycle at whose end the master is no
        longer RUNNING or has recorded a new fault (the caller then goes on cycle by cycle).

        While the steady state holds, stretches of cycles run in one compiled call
        (:mod:`vrc.controller.servo.block`; position laws); the cycles in which anything else
        happens go by :meth:`cycle`. :attr:`block_compute_s` adds up the controller's own wall
        time (law, encoding, decoding) of the cycles run here."""
        return self._run_block(ref_cmd, ref_pos, self.block_path)

    def run_block_reference(self, ref_cmd: JointBlock, ref_pos: np.ndarray) -> ServoBlock:
        """:meth:`run_block` cycle by cycle (:meth:`cycle`), the reference of the block path."""
        return self._run_block(ref_cmd, ref_pos, False)

    def _run_block(self, ref_cmd: JointBlock, ref_pos: np.ndarray, fast: bool) -> ServoBlock:
        master, system = self.master, self.system
        k, n = len(ref_cmd), self.robot.dof
        faults = len(master.faults)
        costs = self.block_costs = []  # (cycles, controller s) per stretch, in order
        first = run_steady_block(self, ref_cmd, ref_pos) if fast else None
        if first is not None:
            costs.append((first.cycles, first.compute_s))
            if first.cycles == k or master.state is not MasterState.RUNNING \
                    or len(master.faults) != faults:  # (the common case: one compiled stretch)
                self.block_compute_s += first.compute_s
                return ServoBlock(first.cycles, first.q, first.qd, first.tau, first.tau_joint,
                                  first.time)
        q, qd = np.empty((k, n)), np.empty((k, n))
        tau, tau_joint, times = np.empty((k, n)), np.empty((k, n)), np.empty(k)
        done = 0
        compute = 0.0
        if first is not None:
            done = first.cycles
            q[:done], qd[:done], tau[:done] = first.q, first.qd, first.tau
            tau_joint[:done], times[:done] = first.tau_joint, first.time
            compute = first.compute_s
        tried = fast and first is None  # (that attempt failed: the first cycle in Python)
        perf = time.perf_counter
        while done < k:
            if fast and not tried:
                part = run_steady_block(self, _rows(ref_cmd, done), ref_pos[done:])
                if part is not None:
                    j = done + part.cycles
                    q[done:j], qd[done:j], tau[done:j] = part.q, part.qd, part.tau
                    tau_joint[done:j], times[done:j] = part.tau_joint, part.time
                    compute += part.compute_s
                    costs.append((part.cycles, part.compute_s))
                    done = j
                    if master.state is not MasterState.RUNNING or len(master.faults) != faults:
                        break  # (a block that ended where the drives' supervision acted)
                    continue
            tried = False
            master.sync()
            c0 = perf()
            fb = master.feedback()
            cmd = self.command_for(fb, ref_cmd.row(done), ref_pos[done])
            image = master.prepare(cmd)
            spent = perf() - c0
            compute += spent
            costs.append((1, spent))
            master.transmit(image)
            system.advance(self.profile.cycle_s)
            q[done], qd[done], tau[done] = fb.q, fb.qd, cmd.torque
            tau_joint[done], times[done] = system.tau_joint, system.time
            done += 1
            if master.state is not MasterState.RUNNING or len(master.faults) != faults:
                break
        self.block_compute_s += compute
        return ServoBlock(done, q[:done], qd[:done], tau[:done], tau_joint[:done], times[:done])

    # ------------------------------------------------------------------ running

    def run(
        self,
        reference: object,
        extra_s: float = 0.2,
        on_cycle: Callable[[ServoSim, int, float], None] | None = None,
        stop_after_fault_s: float = 0.3,
    ) -> ServoRun:
        """Track ``reference`` (an object with ``duration`` and ``sample(t)``) plus ``extra_s`` s
        of settling. ``on_cycle(sim, k, t)`` runs before cycle k (fault injection in tests).
        After a fault the run goes on ``stop_after_fault_s`` s so the stop is in the trace."""
        ref0 = reference.sample(0.0)
        if self.master is None:
            self.start(ref0.q)
        dt = self.profile.cycle_s
        steps = math.ceil((reference.duration + extra_s) / dt)
        master = self.master
        perf = time.perf_counter
        wall0, cpu0 = perf(), time.thread_time()
        # The reference is known ahead: sample it for every cycle at once (vectorized), at the
        # interpolation knots, and interpolate the set-points of every bus cycle between them.
        ts = np.arange(steps) * dt
        now_q = _sample_many(reference, ts)[0]  # the exact plan: what the error is measured on
        if self.knot_period_s:
            lead = max(self.command_lead, self.position_lead)
            knots = Knots.of(lambda t: _sample_many(reference, t), ts[-1] + lead,
                             self.knot_period_s, breaks=getattr(reference, "breaks", None))
            setpoints = knots.evaluate
        else:
            def setpoints(t):
                return _sample_many(reference, t)
        c_q, c_qd, c_qdd = setpoints(ts + self.command_lead)
        p_q = setpoints(ts + self.position_lead)[0]
        if hasattr(self.servo, "reset_clock"):  # laws with a time profile (hybrid: λ(t))
            self.servo.reset_clock(self.command_lead, dt)
        probes = tuple(self.probes.items())
        probed = {name: [] for name, _ in probes}
        if on_cycle is None and not probes:  # nothing asks for each cycle: blocks of cycles
            k, q, qd, tau, compute = self._run_blocks(
                JointBlock(c_q, c_qd, c_qdd), p_q, ts, stop_after_fault_s)
        else:
            k, q, qd, tau, compute = self._run_cycles(
                c_q, c_qd, c_qdd, p_q, ts, on_cycle, probes, probed, stop_after_fault_s)
        wall, cpu = perf() - wall0, time.thread_time() - cpu0
        stats = master.bus.hub.cycle_stats if hasattr(master.bus, "hub") else None
        return ServoRun(
            self.law, self.profile, ts[:k], now_q[:k], q, qd, tau, compute,
            wall, tuple(master.faults), master.state, stats.load if stats else 0.0,
            {name: np.array(values) for name, values in probed.items()}, cpu,
        )

    def _run_blocks(self, ref_cmd: JointBlock, p_q: np.ndarray, ts: np.ndarray,
                    stop_after_fault_s: float) -> tuple:
        """:meth:`run`'s loop through :meth:`run_block`: (cycles, q, q̇, τ, compute_s per cycle);
        a compiled stretch's controller time is spread evenly over its cycles
        (:attr:`block_costs`), a cycle run in Python has its own."""
        master = self.master
        steps = len(ts)
        parts, compute = [], []
        stop_at, last = None, steps - 1
        k = 0
        while k <= last:
            # (a fault already recorded: one cycle, so that the stop is timed from it)
            end = k + 1 if master.faults and stop_at is None else last + 1
            part = self.run_block(_rows(ref_cmd, k, end), p_q[k:end])
            parts.append(part)
            compute.extend(np.full(c, s / c) for c, s in self.block_costs)
            k += part.cycles
            t = float(ts[k - 1])
            if master.faults and stop_at is None:
                stop_at = t + stop_after_fault_s
                last = min(last, int(np.searchsorted(ts, stop_at, side="left")))
            if stop_at is not None and t >= stop_at:
                break
        q, qd, tau = (np.concatenate([getattr(p, name) for p in parts])
                      for name in ("q", "qd", "tau"))
        return k, q, qd, tau, np.concatenate(compute)

    def _run_cycles(self, c_q, c_qd, c_qdd, p_q, ts, on_cycle, probes, probed,
                    stop_after_fault_s: float) -> tuple:
        """:meth:`run`'s loop cycle by cycle (an ``on_cycle`` hook or probes)."""
        master, system, command_for = self.master, self.system, self.command_for
        prepare, transmit = master.prepare, master.transmit
        perf = time.perf_counter
        dt = self.profile.cycle_s
        n = self.robot.dof
        stop_at = None
        k = 0
        # (per cycle: Python floats and row lists, appended; the arrays are built at the end)
        refs = [JointReference(a, b, c) for a, b, c in zip(c_q, c_qd, c_qdd, strict=True)]
        targets = list(p_q)
        qs, qds, taus, compute = [], [], [], []
        for k, t in enumerate(ts.tolist()):
            if on_cycle is not None:
                on_cycle(self, k, t)
            master.sync()
            c0 = perf()
            fb = master.feedback()
            cmd = command_for(fb, refs[k], targets[k])
            image = prepare(cmd)
            compute.append(perf() - c0)  # the controller's own work; delivery is the drives'
            transmit(image)
            qs.append(fb.q)
            qds.append(fb.qd)
            taus.append(np.array(cmd.torque, dtype=float))
            for name, probe in probes:
                probed[name].append(probe())
            system.advance(dt)
            if master.faults and stop_at is None:
                stop_at = t + stop_after_fault_s
            if stop_at is not None and t >= stop_at:
                break
        k += 1
        q, qd, tau = (np.array(rows, dtype=float).reshape(k, n) for rows in (qs, qds, taus))
        return k, q, qd, tau, np.array(compute)

    def close(self) -> None:
        """Detach the master and shut the buses down."""
        if self.master is not None:
            self.master.close()
            self.master.bus.shutdown()
        if self.system is not None and hasattr(self.system, "bus"):
            self.system.bus.shutdown()


def _sample_many(reference: object, t: np.ndarray) -> tuple[np.ndarray, ...]:
    """q, q̇, q̈ (k, n) of ``reference`` at times ``t`` (k,), vectorized when it can be."""
    if hasattr(reference, "sample_many"):
        return reference.sample_many(t)
    samples = [reference.sample(float(ti)) for ti in t]
    return tuple(np.array([getattr(s, name) for s in samples]) for name in ("q", "qd", "qdd"))


def reference_scenario(robot: object, fraction: float = 0.7) -> object:
    """The reference joint trajectory of the servo tests and benches: every axis out and back at
    ``fraction`` of its velocity and acceleration limits (see
    :func:`vrc.controller.servo.exercise_trajectory`)."""
    from vrc.controller.servo import exercise_trajectory

    return exercise_trajectory(robot.q_min, robot.q_max, robot.qd_max, robot.qdd_max, fraction)



@dataclass(frozen=True)
class LiveReport:
    """A real-time run on a threaded bus: timing as measured (wall clock), tracking as traced.

    ``jitter_s`` (k,) is each SYNC's send time minus its schedule; ``missed`` the cycles whose
    deadline passed before the previous cycle had finished (skipped, not made up); ``motion_s``
    the simulated time the reference ran (cycles after every axis was enabled).
    """

    interface: str
    cycle_s: float
    cycles: int
    missed: int
    jitter_s: np.ndarray
    stats: ErrorStats
    faults: tuple[Fault, ...]
    final_state: MasterState
    wall_s: float
    motion_s: float = 0.0

    def describe(self) -> str:
        """One paragraph for reports."""
        j = np.abs(self.jitter_s) * 1e3
        return (
            f"{self.interface}: {self.cycles} cycles of {self.cycle_s * 1e3:g} ms in "
            f"{self.wall_s:.2f} s wall, {self.missed} missed; SYNC jitter p50 "
            f"{np.percentile(j, 50):.3f} ms, p99 {np.percentile(j, 99):.3f} ms, "
            f"max {j.max():.3f} ms; motion {self.motion_s:.2f} s, max joint error "
            f"{self.stats.max_all * 1e3:.2f} mrad; faults: "
            f"{'; '.join(f.describe() for f in self.faults) or 'none'}"
        )


def run_live(
    robot: object,
    reference: object,
    interface: str = "virtual",
    channel: str = "vrc-live",
    law: ControlLaw = ControlLaw.DECENTRALIZED,
    cycle_s: float = 0.010,
    total_s: float = 2.0,
    max_wall_s: float = 20.0,
) -> LiveReport:
    """Run ``reference`` with ``law`` on a threaded python-can bus (``virtual`` or ``socketcan``)
    paced by the wall clock at ``cycle_s`` for ``total_s`` s (after start-up). The drives run
    in their Notifier thread and advance their plant on each SYNC; this is the one place where
    the servo layer reads the wall clock (the real-time pacer at the edge, DESIGN.md "Time")."""
    import threading

    import can

    drive_bus = can.Bus(interface=interface, channel=channel)
    master_bus = can.Bus(interface=interface, channel=channel)
    params = axis_params(robot)
    q0 = reference.sample(0.0).q
    system = DriveSystem(drive_bus, params, dynamics=robot, q0=q0, auto_advance=True)
    n = robot.dof
    config = MasterConfig(node_ids=tuple(range(1, n + 1)), torque_mode=False, cycle_s=cycle_s,
                          heartbeat_ms=100, heartbeat_consumer_s=0.35)
    synced = 0  # SYNCs sent: the drives' plant advances one period per SYNC

    def clock() -> float:
        # The virtual clock: SYNCs × period (the pacer keeps it on the wall clock when the host
        # keeps up). Supervision runs on it, like the drives' heartbeat producers do.
        return synced * cycle_s

    master = CanopenMaster(master_bus, params, config, clock=clock)
    servo = make_law(law, robot, robot.gains)
    sleeper = threading.Event()
    jitter, errors = [], []
    missed = 0
    wall0 = time.perf_counter()
    try:
        system.start()
        system.power_on()
        master.boot()
        master.configure()
        master.enable()
        start = time.perf_counter()
        steps = round(total_s / cycle_s)
        sync_motion = None
        k = 0

        def motion_done() -> bool:
            return sync_motion is not None and (synced - sync_motion) * cycle_s > reference.duration

        # At least total_s of paced cycles; on a slow host (an emulated guest) more cycles until
        # the motion is through, up to max_wall_s.
        while k < steps or (not motion_done() and time.perf_counter() - start < max_wall_s):
            due = start + k * cycle_s
            wait = due - time.perf_counter()
            if wait > 0:
                sleeper.wait(wait)
            jitter.append(time.perf_counter() - due)
            master.sync()
            synced += 1
            fb = master.feedback()
            if sync_motion is None and master.state is MasterState.RUNNING:
                sync_motion = synced
            # Simulated time, counted in SYNCs: a skipped deadline delays the motion, it does
            # not make the reference jump ahead of the plant.
            t = 0.0 if sync_motion is None else (synced - sync_motion) * cycle_s
            ref = reference.sample(t + 1.5 * cycle_s)
            cmd = replace(servo.update(ref, fb.joint),
                          position=reference.sample(t + 2.0 * cycle_s).q)
            master.command(cmd)
            if sync_motion is not None:
                errors.append(reference.sample(t).q - fb.q)
            k += 1
            behind = int((time.perf_counter() - start) / cycle_s) - k
            if behind > 0:  # the next deadline(s) already passed: skip them, do not bunch up
                missed += behind
                k += behind
    finally:
        wall = time.perf_counter() - wall0
        master.close()
        system.stop()
        master_bus.shutdown()
        drive_bus.shutdown()
    err = np.array(errors) if errors else np.zeros((1, n))
    return LiveReport(interface, cycle_s, len(jitter), missed, np.array(jitter),
                      ErrorStats.of(err), tuple(master.faults), master.state, wall,
                      len(errors) * cycle_s)


def _rows(block: JointBlock, start: int, end: int | None = None) -> JointBlock:
    """Rows ``start:end`` of ``block`` (views)."""
    return JointBlock(block.q[start:end], block.qd[start:end], block.qdd[start:end])
