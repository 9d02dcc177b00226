"""`vrc bench model`: median per-call time of the robot model's methods on ``puma560``.

Each method is called on a fixed set of random states (so the figures do not flatter a single
cached pose); the median over many calls is reported because the machines are shared and noisy.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from vrc.controller.bench.report import BenchReport, BenchRow, Better
from vrc.controller.model import load_robot

#: the issue's targets: every call ≤ 10 µs median, inverse kinematics ≤ 50 µs
TARGET_US = {"fk": 10.0, "jacobian": 10.0, "ik": 50.0, "rnea": 10.0, "mass_matrix": 10.0,
             "forward_dynamics": 10.0, "inverse_dynamics": 10.0, "config_of": 10.0}


def _median_us(call: Callable[[int], object], n_states: int, repeats: int) -> float:
    """Median wall time (µs) of ``call(i)`` over ``repeats`` rounds of ``n_states`` calls."""
    samples = []
    clock = time.perf_counter
    for _ in range(repeats):
        for i in range(n_states):
            t0 = clock()
            call(i)
            samples.append(clock() - t0)
    return float(np.median(samples)) * 1e6


def run(quick: bool = False, robot_name: str = "puma560") -> BenchReport:
    """Measure the model calls; ``quick`` uses fewer repetitions."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(2024)
    n_states = 64
    qs = rng.uniform(robot.q_min, robot.q_max, size=(n_states, robot.dof))
    qds = rng.uniform(-robot.qd_max, robot.qd_max, size=(n_states, robot.dof))
    qdds = rng.uniform(-robot.qdd_max, robot.qdd_max, size=(n_states, robot.dof))
    poses = [robot.fk(q) for q in qs]
    configs = [robot.config_of(q) for q in qs]
    taus = [robot.inverse_dynamics(q, qd, qdd) for q, qd, qdd in zip(qs, qds, qdds, strict=True)]
    calls: dict[str, Callable[[int], object]] = {
        "fk": lambda i: robot.fk(qs[i]),
        "jacobian": lambda i: robot.jacobian(qs[i]),
        "ik": lambda i: robot.ik(poses[i], configs[i]),
        "config_of": lambda i: robot.config_of(qs[i]),
        "rnea": lambda i: robot.rnea(qs[i], qds[i], qdds[i]),
        "inverse_dynamics": lambda i: robot.inverse_dynamics(qs[i], qds[i], qdds[i]),
        "mass_matrix": lambda i: robot.mass_matrix(qs[i]),
        "forward_dynamics": lambda i: robot.forward_dynamics(qs[i], qds[i], taus[i]),
    }
    repeats = 10 if quick else 100
    rows = []
    for name, call in calls.items():
        for i in range(n_states):  # warm-up
            call(i)
        rows.append(BenchRow(name, _median_us(call, n_states, repeats), "us", TARGET_US[name],
                             Better.LOWER))
    return BenchReport("model", tuple(rows), notes=f"robot {robot_name}, median per call, "
                       f"{n_states} random states x {repeats} rounds")
