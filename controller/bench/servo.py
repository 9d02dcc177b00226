"""`vrc bench servo`: real-time factor of the lock-step servo stack and the controller's cycle cost.

For each law the reference 6-axis scenario (puma560, every axis at 70 % of its limits) runs in
lock-step with the full PDO exchange: SYNC, every TPDO and RPDO through the CANopen master and
the emulated CiA 402 drives, drive loops and plant at 4 kHz (with nobody else on the bus the PDO
values pass directly, the frames still timed and counted: CanopenMaster.attach_drives).
Real-time factor = simulated s per wall s of that loop (medians of repeated runs), and per CPU s
of its thread (what a busy shared host does not inflate as much); controller compute = decode +
supervision + law + encode per cycle (p50 / p99 over all cycles of all runs). The two target laws
run a second time with a listener on the bus (the frame-by-frame path a ``can.Logger`` takes),
for comparison.
"""

from __future__ import annotations

import numpy as np
from vrc.controller.bench.report import BenchReport, BenchRow, Better

# The targets (issue 12): computed torque at 1 kHz on CAN FD, decentralized at 4 ms / 4 kHz.
TARGETS = {"computed-torque": 20.0, "decentralized": 40.0}


def run(quick: bool = False) -> BenchReport:
    """Measure every law; ``quick`` runs each once on a shorter stretch (smoke test)."""
    from vrc.controller.model import load_robot
    from vrc.controller.servo import JOINT_LAWS, CycloidTrajectory
    from vrc.controller.sim import ServoSim, reference_scenario

    robot = load_robot("puma560")
    reference = reference_scenario(robot, 0.7)
    if quick:
        reference = CycloidTrajectory(reference.start, reference.distance / 4,
                                      reference.period / 4, dwell=0.0)
    repeats = 1 if quick else 3
    rows = []
    for law in JOINT_LAWS:
        factors, cpu_factors, compute = [], [], []
        for _ in range(repeats):
            sim = ServoSim(robot, law)
            try:
                result = sim.run(reference, extra_s=0.0 if quick else 0.2)
            finally:
                sim.close()
            factors.append(result.realtime_factor)
            cpu_factors.append(result.cpu_realtime_factor)
            compute.append(result.compute_s)
        c_us = np.concatenate(compute) * 1e6
        bus = f"{result.profile.cycle_s * 1e3:g} ms {'FD' if result.profile.fd else 'CAN'}"
        rows.append(BenchRow(f"{law.value} real-time factor ({bus})", float(np.median(factors)),
                             "x", TARGETS.get(law.value), Better.HIGHER))
        rows.append(BenchRow(f"{law.value}: sim s / CPU s of the loop",
                             float(np.median(cpu_factors)), "x", None, Better.HIGHER))
        rows.append(BenchRow(f"{law.value} controller cycle p50", float(np.percentile(c_us, 50)),
                             "us"))
        rows.append(BenchRow(f"{law.value} controller cycle p99", float(np.percentile(c_us, 99)),
                             "us"))
        if law.value in TARGETS:  # the same run with a listener: the frame-by-frame bus path
            rows.append(BenchRow(f"{law.value}, listener on the bus: sim s / wall s",
                                 _with_listener(robot, law, reference, repeats, quick), "x",
                                 None, Better.HIGHER))
    rows.extend(_period_cost(robot, 50 if quick else 400))
    rows += _task_laws(robot, repeats, quick)
    notes = ("lock-step, full PDO exchange, 6 drives + plant at 4 kHz; real-time factor = "
             "simulated s / wall s (median of runs; 'CPU s': the loop's own thread CPU time, "
             "which a busy shared host does not inflate as much); controller cycle = decode + "
             "law + encode (on the block path, where many cycles run in one compiled call, "
             "the block's controller time divided by its cycles: for the position laws their "
             "set-points encoded and feedback decoded, vectorized; for the torque laws, whose "
             "law runs inside the compiled loop, the whole loop, drives and plant included, "
             "an upper bound); "
             "period = drive loops + plant over one 4 ms bus period (16 inner steps)")
    return BenchReport("servo", tuple(rows), notes)


def _with_listener(robot, law, reference, repeats: int, quick: bool) -> float:
    """Median real-time factor with a listener on the bus (as a ``can.Logger`` would be): every
    frame goes through the hub one by one and is built as a python-can ``Message`` for it."""
    from vrc.controller.sim import ServoSim

    factors = []
    for _ in range(repeats):
        sim = ServoSim(robot, law, listeners=[_discard])
        try:
            factors.append(sim.run(reference, extra_s=0.0 if quick else 0.2).realtime_factor)
        finally:
            sim.close()
    return float(np.median(factors))


def _discard(msg: object) -> None:
    """A listener that looks at nothing."""


def _period_cost(robot, repeats: int) -> list[BenchRow]:
    """One 4 ms bus period of the drives and the plant (16 inner steps, every brake open), three
    ways: all compiled (the kernel's own ABA), compiled loops calling Pinocchio's ``aba`` per
    step, and the pure-Python reference. Median µs per period."""
    import time

    from vrc.controller.servo import ControlLaw
    from vrc.controller.sim import ServoSim
    from vrc.drives import kernel

    sim = ServoSim(robot, ControlLaw.DECENTRALIZED)
    sim.start(robot.home)
    try:
        system = sim.system
        lp, plant = system.loops, system.plant
        h, steps = system.h, round(0.004 / system.h)
        sp = lp.setpoints()
        state = (plant.q.copy(), plant.qd.copy(), lp.st.copy())

        def reset():
            plant.q, plant.qd = state[0].copy(), state[1].copy()
            lp.st[:] = state[2]

        def compiled_loops(q, qd):
            return lp.step_compiled(np.array(q), np.array(qd), sp)

        ways = {"period, all compiled (kernel ABA)": lambda: plant.run_compiled(
                    steps, h, sp, lp.prm, lp.st),
                "period, compiled loops + pin.aba per step": lambda: plant.run_free(
                    steps, compiled_loops),
                "period, pure-Python reference": lambda: plant.run_free(steps, lp.step)}
        if not kernel.AVAILABLE:
            ways = {"period, pure-Python reference": ways["period, pure-Python reference"]}
        rows = []
        for name, way in ways.items():
            times = []
            for _ in range(repeats if "Python" not in name else max(repeats // 10, 5)):
                reset()
                t0 = time.perf_counter()
                way()
                times.append(time.perf_counter() - t0)
            rows.append(BenchRow(name, float(np.median(times)) * 1e6, "us"))
        return rows
    finally:
        sim.close()
def _task_laws(robot: object, repeats: int, quick: bool) -> list[BenchRow]:
    """Seed 000's laws on their reference scenarios (controller.task_scenarios): the Cartesian
    law on the planned MOVE LINEAR, the hybrid law on the grinding pass (contact in the plant)."""
    from vrc.controller import task_scenarios as ts
    from vrc.controller.contact import PenaltyContact
    from vrc.controller.model import load_robot
    from vrc.controller.model.fivebar import FiveBarPlant
    from vrc.controller.servo import ControlLaw
    from vrc.controller.sim import ServoSim

    line, _, _ = ts.line_reference(robot)
    grind, cell, _ = ts.grinding_case(robot)
    if quick:  # the first 0.2 s of each (smoke test)
        line, grind = _Head(line, 0.2), _Head(grind, 0.2)
    fivebar = load_robot("fivebar")
    five = ts.fivebar_reference(fivebar)
    if quick:
        five = _Head(five, 0.2)
    cases = (("cartesian", ControlLaw.CARTESIAN, line, None),
             ("hybrid", ControlLaw.HYBRID, grind, cell),
             ("parallel", ControlLaw.PARALLEL, five, None))
    rows = []
    for name, law, reference, c in cases:
        factors, compute = [], []
        for _ in range(repeats):
            world = PenaltyContact(robot, c.contact_surface) if c is not None else None
            if law is ControlLaw.PARALLEL:
                plant = FiveBarPlant(fivebar, fivebar.home, 1.0 / 4000.0)
                sim = ServoSim(fivebar, law, plant=plant)
            else:
                sim = ServoSim(robot, law, cell=c, world=world)
            try:
                result = sim.run(reference, extra_s=0.0 if quick else 0.2)
            finally:
                sim.close()
            factors.append(result.realtime_factor)
            compute.append(result.compute_s)
        c_us = np.concatenate(compute) * 1e6
        what = "five-bar" if law is ControlLaw.PARALLEL else "puma560"
        rows.append(BenchRow(f"{name} real-time factor (1 ms FD, {what})",
                             float(np.median(factors)),
                             "x", None, Better.HIGHER))
        rows.append(BenchRow(f"{name} controller cycle p50", float(np.percentile(c_us, 50)),
                             "us"))
        rows.append(BenchRow(f"{name} controller cycle p99", float(np.percentile(c_us, 99)),
                             "us"))
    return rows


class _Head:
    """The first ``duration`` s of a reference."""

    def __init__(self, reference: object, duration: float) -> None:
        self.reference, self.duration = reference, duration

    def sample(self, t: float):
        return self.reference.sample(t)

    def sample_many(self, t):
        return self.reference.sample_many(t)
