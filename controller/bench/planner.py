"""`vrc bench planner`: planning speed on the default robot (puma560) and industrial6.

Figures are medians over repetitions of the process CPU time (time.process_time: the code is
single-threaded, and the machines are shared, so wall-clock time mostly measures the others):
  * PTP plan: one synchronized joint move between random configurations (target ≤ 1 ms);
  * LINEAR with inversion: a 1 s LINEAR move inverted at 100 Hz (101 knots) (≤ 10 ms);
  * time-optimal scaling: a 6-axis spline path on 1000 grid points with velocity,
    acceleration and torque (friction included) limits (≤ 25 ms); toppra on the same path and
    machine is reported next to it when installed (issue 4 quotes about 22 ms for it).
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from vrc.controller.bench.report import BenchReport, BenchRow
from vrc.controller.model import load_robot
from vrc.planner import (
    Fly,
    Interpolation,
    JointState,
    Move,
    SplinePath,
    join,
    plan_cartesian,
    plan_ptp,
    time_optimal,
)

READY_PUMA = np.array([0.2, 0.8, -2.8, 0.3, 0.7, 0.2])
READY_IND6 = np.array([0.3, 0.9, -0.5, 0.3, 0.6, 0.3])


def _median_ms(fn, repeat: int, number: int = 1) -> float:
    fn()  # warm-up (first calls allocate)
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        for _ in range(number):
            fn()
        times.append((time.process_time() - t0) / number)
    return statistics.median(times) * 1e3


def _ptp_ms(robot, repeat: int) -> float:
    rng = np.random.default_rng(1)
    pairs = [(rng.uniform(robot.q_min, robot.q_max), rng.uniform(robot.q_min, robot.q_max))
             for _ in range(50)]
    it = iter(range(10**9))

    def one():
        a, b = pairs[next(it) % len(pairs)]
        plan_ptp(robot, a, b)

    return _median_ms(one, repeat, number=20)


def _linear_1s(robot):
    t1 = robot.fk(READY_PUMA)
    target = t1.copy()
    target[:3, 3] += (0.0, 0.2, 0.0)
    # 0.2 m at 0.21 m/s with 4 m/s² ramps: 1.005 s of motion, within every joint limit
    move = Move(Interpolation.LINEAR, target, lin_spd=0.21)
    return move


def _linear_ms(robot, repeat: int) -> tuple[float, float, int]:
    move = _linear_1s(robot)
    seg = plan_cartesian(robot, move, JointState(READY_PUMA))
    ms = _median_ms(lambda: plan_cartesian(robot, move, JointState(READY_PUMA)), repeat)
    return ms, seg.duration, seg.joints.u.size


def _blend_ms(robot, repeat: int) -> float:
    t0 = robot.fk(READY_PUMA)
    p1, p2 = t0.copy(), t0.copy()
    p1[:3, 3] += (-0.12, 0.06, 0.0)
    p2[:3, 3] = p1[:3, 3] + (0.0, 0.0, 0.12)
    a = plan_cartesian(robot, Move(Interpolation.LINEAR, p1, lin_spd=0.3), JointState(READY_PUMA))
    b = plan_cartesian(robot, Move(Interpolation.LINEAR, p2, lin_spd=0.3),
                       JointState(a.sample(a.duration).q))
    return _median_ms(lambda: join(robot, [a, b], [Fly()]), repeat)


def _topp_path(robot):
    rng = np.random.default_rng(5)
    wp = np.clip(READY_IND6 + rng.uniform(-0.7, 0.7, (5, 6)), robot.q_min, robot.q_max)
    return np.linspace(0.0, 1.0, 5), wp


def _topp_ms(robot, repeat: int) -> tuple[float, float]:
    ss, wp = _topp_path(robot)
    path = SplinePath(ss, wp)
    seg = time_optimal(robot, path, 1000)
    return _median_ms(lambda: time_optimal(robot, path, 1000), repeat), seg.duration


def _toppra_ms(robot, repeat: int) -> float | None:
    try:
        import toppra as ta
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError:  # test-only reference; the bench works without it
        return None
    ta.setup_logging("WARNING")
    ss, wp = _topp_path(robot)

    def run():
        cons = [constraint.JointVelocityConstraint(np.vstack([-robot.qd_max, robot.qd_max]).T),
                constraint.JointAccelerationConstraint(
                    np.vstack([-robot.qdd_max, robot.qdd_max]).T),
                constraint.JointTorqueConstraint(
                    robot.inverse_dynamics, np.vstack([-robot.tau_peak, robot.tau_peak]).T,
                    np.zeros(robot.dof))]
        inst = algo.TOPPRA(cons, ta.SplineInterpolator(ss, wp),
                           gridpoints=np.linspace(0.0, 1.0, 1001), solver_wrapper="seidel")
        inst.compute_trajectory(0.0, 0.0)

    return _median_ms(run, max(repeat // 3, 2))


def run(quick: bool = False) -> BenchReport:
    """Measure the planner figures of issue 4."""
    repeat = 3 if quick else 15
    puma = load_robot("puma560")
    ind6 = load_robot("industrial6")
    ptp = _ptp_ms(puma, repeat)
    lin, lin_dur, knots = _linear_ms(puma, repeat)
    blend = _blend_ms(puma, repeat)
    topp, topp_dur = _topp_ms(ind6, repeat)
    rows = [
        BenchRow("ptp_plan_ms", ptp, "ms", 1.0),
        BenchRow("linear_1s_100hz_plan_ms", lin, "ms", 10.0),
        BenchRow("cartesian_blend_plan_ms", blend, "ms"),
        BenchRow("time_optimal_1000_grid_ms", topp, "ms", 25.0),
    ]
    ref = _toppra_ms(ind6, repeat)
    if ref is not None:
        rows.append(BenchRow("toppra_1000_grid_ms_same_machine", ref, "ms"))
    notes = (f"LINEAR: {lin_dur:.3f} s of motion, {knots} inversion knots (puma560); "
             f"time-optimal: industrial6 spline path, {topp_dur:.3f} s, torque with friction")
    return BenchReport("planner", tuple(rows), notes)
