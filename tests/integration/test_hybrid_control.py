"""Seed 000's constrained motion with a commanded normal force, through the whole lock-step stack
(law → CANopen master → CAN FD 1 kHz → drives → plant with penalty contact from the cell file):

* the seed's 2R on a circle (MOVE CIRCULAR over the top of a disc): the tip stays on the curve
  (constraint error = the penalty penetration λ/k), the contact force measured by the plant's
  sensor tracks λ(t), the tangential motion does not change when λ(t) does, and the normal
  component λ∇F does no work (∫ τ_nᵀ q̇ dt ≈ 0, the seed's λ dF/dt = 0);
* (the 6-axis grinding pass with a force step: tests/integration/test_task_programs.py, grind);
* with 20 % mass error in the controller's model the constrained 2R stays bounded.
"""

from __future__ import annotations

import numpy as np
import pytest
from vrc.controller.cell import parse_cell
from vrc.controller.model import load_robot
from vrc.controller.servo.reference import PlannedReference
from vrc.controller.task_scenarios import run_hybrid
from vrc.planner import Interpolation, JointState, Move, plan_move

CENTER, RADIUS = np.array([0.5, 0.0]), 0.25  # the seed's circle: centre (l0, 0), radius l3
STIFFNESS = 1.0e5


def disc_cell(profile: str):
    return parse_cell(f"""
[[surface]]
name = "disc"
kind = "circle"
center = [{CENTER[0] * 1e3}, {CENTER[1] * 1e3}]
radius = {RADIUS * 1e3}
material = "inside"
stiffness = {STIFFNESS}
damping = 300.0
friction = 0.0
[contact]
surface = "disc"
profile = {profile}
""")


def _on_circle(phi):
    t = np.eye(4)
    t[:2, 3] = CENTER + RADIUS * np.array([np.cos(phi), np.sin(phi)])
    return t


def _hybrid_run(robot, cell, reference, model=None):
    run = run_hybrid(robot, cell, reference, model=model)
    assert run.faults == ()
    return run


@pytest.fixture(scope="module")
def arm2():
    return load_robot("planar2r")


@pytest.fixture(scope="module")
def arc(arm2):
    q0 = arm2.ik(_on_circle(0.75 * np.pi))
    seg = plan_move(arm2, Move(Interpolation.CIRCULAR, _on_circle(0.25 * np.pi),
                               via=_on_circle(0.5 * np.pi), lin_spd=0.3), JointState(q0))
    return PlannedReference(seg)


@pytest.fixture(scope="module")
def circle_runs(arm2, arc):
    constant = disc_cell("[[0.0, 10.0]]")
    varying = disc_cell("[[0.0, 10.0], [0.5, 40.0], [1.0, 10.0]]")
    return {name: (cell, _hybrid_run(arm2, cell, arc))
            for name, cell in (("constant", constant), ("varying", varying))}


def _moving(run, reference):
    """Cycles while the reference moves, after the first 50 ms of contact transient."""
    return (run.t > 0.05) & (run.t < reference.duration)


def test_tip_stays_on_the_circle(arm2, circle_runs):
    for cell, run in circle_runs.values():
        d = np.array([cell.contact_surface.distance(arm2.fk(q)[:3, 3]) for q in run.q])
        lam = run.extra["lam"]
        # The constraint error is the penalty spring's compression λ/k, nothing else.
        assert np.max(np.abs(d)) < 40.0 / STIFFNESS + 1e-4
        late = run.t > 0.05
        np.testing.assert_allclose(-d[late], lam[late] / STIFFNESS, atol=6e-5)


def test_normal_force_tracks_lambda(circle_runs, arc):
    print(f"\nplanar2r on the seed's circle: normal force error f_n - lambda (N), "
          f"{arc.duration:.2f} s arc")
    print(f"{'lambda(t)':<12}{'max':>8}{'rms':>8}")
    for name, (_, run) in circle_runs.items():
        window = _moving(run, arc)
        err = (run.extra["f_n"] - run.extra["lam"])[window]
        print(f"{name:<12}{np.abs(err).max():8.3f}{np.sqrt(np.mean(err**2)):8.3f}")
        assert np.sqrt(np.mean(err**2)) < 0.5 and np.abs(err).max() < 3.0


def test_tangential_motion_does_not_depend_on_lambda(circle_runs, arc):
    a, b = circle_runs["constant"][1], circle_runs["varying"][1]
    assert np.ptp(b.extra["lam"]) > 25.0  # λ really changed by 30 N
    swept = np.ptp(a.extra["phi"])
    assert swept > 1.5  # a quarter circle
    assert np.max(np.abs(a.extra["phi"] - b.extra["phi"])) < 1e-4
    assert np.max(np.abs(a.extra["phi_d"] - a.extra["phi"])) < 1e-3


def test_normal_component_does_no_work(circle_runs, arc):
    for _, run in circle_runs.values():
        power = np.einsum("ij,ij->i", run.extra["tau_n"], run.qd)
        work = float(np.sum(power) * run.profile.cycle_s)
        # what the same force would do along the path: λ × arc length
        scale = float(np.max(run.extra["lam"])) * RADIUS * np.pi / 2
        assert abs(work) < 2e-3 * scale


def test_constrained_2r_with_twenty_percent_mass_error_stays_bounded(arm2, arc, circle_runs):
    cell, exact = circle_runs["constant"]
    run = _hybrid_run(arm2, cell, arc, model=arm2.perturbed(1.2))
    e = run.extra["phi_d"] - run.extra["phi"]
    e_exact = exact.extra["phi_d"] - exact.extra["phi"]
    assert np.abs(e_exact).max() < np.abs(e).max() < 0.01
    err = (run.extra["f_n"] - run.extra["lam"])[_moving(run, arc)]
    assert np.abs(err).max() < 5.0
