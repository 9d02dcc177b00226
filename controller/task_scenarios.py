"""The reference scenarios of seed 000's task-space laws, shared by `vrc servo --law` and
`vrc bench servo`: a planned MOVE LINEAR of puma560 (Cartesian law), the seed's 2R pressing on
a circle and a puma560 grinding pass on a plate with a force step (hybrid law).

Each ``*_rows`` function runs its cases on the whole lock-step stack and returns table rows
(dicts of plain numbers, SI except where the key says mm / mrad / N).
"""

from __future__ import annotations

import numpy as np
from vrc.controller.cell import parse_cell
from vrc.controller.contact import PenaltyContact
from vrc.controller.servo import ControlLaw
from vrc.controller.servo.cartesian import pose_error
from vrc.controller.servo.reference import PlannedReference
from vrc.controller.sim import ServoSim
from vrc.planner import Interpolation, JointState, Move, plan_move

__all__ = ["LINE_START", "cartesian_rows", "circle_reference", "grinding_case", "hybrid_rows",
           "line_reference"]

#: puma560 joints (rad) where the Cartesian and grinding scenarios start
LINE_START = np.array([0.0, 0.6, -2.2, 0.0, -0.8, 0.0])
CIRCLE_CENTER, CIRCLE_RADIUS = np.array([0.5, 0.0]), 0.25  # the seed's (l0, 0) and l3, m


def line_reference(robot: object, shift=(0.0, 0.35, -0.1), speed: float = 0.6):
    """A MOVE LINEAR of the tool by ``shift`` (3,) m at ``speed`` m/s from LINE_START, planned
    by the planner; returns (reference, start pose (4, 4), target pose (4, 4))."""
    t0 = robot.fk(LINE_START)
    t1 = t0.copy()
    t1[:3, 3] += np.asarray(shift, float)
    seg = plan_move(robot, Move(Interpolation.LINEAR, t1, lin_spd=speed), JointState(LINE_START))
    return PlannedReference(seg), t0, t1


def _cartesian_error(robot, run) -> tuple[np.ndarray, np.ndarray]:
    e = np.array([pose_error(robot.fk(a), robot.fk(b))
                  for a, b in zip(run.q_ref, run.q, strict=True)])
    return np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)


def cartesian_rows(robot: object, mass_error: float = 0.2) -> list[dict]:
    """Cartesian error of computed torque, the Cartesian law and the Cartesian law with a model
    whose masses are × (1 + ``mass_error``), on :func:`line_reference`."""
    reference, _, _ = line_reference(robot)
    cases = [("computed-torque", ControlLaw.COMPUTED_TORQUE, None),
             ("cartesian", ControlLaw.CARTESIAN, None)]
    if mass_error:
        cases.append((f"cartesian, model mass x{1 + mass_error:g}", ControlLaw.CARTESIAN,
                      robot.perturbed(1.0 + mass_error)))
    rows = []
    for label, law, model in cases:
        sim = ServoSim(robot, law, model=model)
        try:
            run = sim.run(reference)
        finally:
            sim.close()
        pos, rot = _cartesian_error(robot, run)
        report = getattr(sim.servo, "report", None)
        rows.append({
            "law": label, "max_mm": 1e3 * pos.max(), "rms_mm": 1e3 * np.sqrt(np.mean(pos**2)),
            "max_mrad": 1e3 * rot.max(), "rms_mrad": 1e3 * np.sqrt(np.mean(rot**2)),
            "damped_cycles": report.damped_cycles if report else 0,
            "faults": [f.describe() for f in run.faults],
            "realtime_factor": run.realtime_factor,
        })
    return rows


def _on_circle(phi: float) -> np.ndarray:
    t = np.eye(4)
    t[:2, 3] = CIRCLE_CENTER + CIRCLE_RADIUS * np.array([np.cos(phi), np.sin(phi)])
    return t


def circle_reference(robot: object, speed: float = 0.3) -> PlannedReference:
    """The seed's 2R: a MOVE CIRCULAR over the top of the circle, from 135° to 45°."""
    q0 = robot.ik(_on_circle(0.75 * np.pi))
    seg = plan_move(robot, Move(Interpolation.CIRCULAR, _on_circle(0.25 * np.pi),
                                via=_on_circle(0.5 * np.pi), lin_spd=speed), JointState(q0))
    return PlannedReference(seg)


def circle_cell(profile: str = "[[0.0, 10.0], [0.5, 40.0], [1.0, 10.0]]"):
    """The disc whose rim is the seed's circle, frictionless, with the force ``profile``."""
    c = CIRCLE_CENTER * 1e3
    return parse_cell(f"""
[[surface]]
name = "disc"
kind = "circle"
center = [{c[0]}, {c[1]}]
radius = {CIRCLE_RADIUS * 1e3}
material = "inside"
stiffness = 1.0e5
damping = 300.0
[contact]
surface = "disc"
profile = {profile}
""", "<circle cell>")


def grinding_case(robot: object):
    """(reference, cell, start pose): a 300 mm MOVE LINEAR on a plate under the tool at
    LINE_START, friction 0.3, λ = 20 N stepping to 40 N at 0.5 s."""
    t0 = robot.fk(LINE_START)
    cell = parse_cell(f"""
[[surface]]
name = "plate"
kind = "plane"
point = [0.0, 0.0, {t0[2, 3] * 1e3}]
normal = [0.0, 0.0, 1.0]
stiffness = 2.0e5
damping = 800.0
friction = 0.3
[contact]
surface = "plate"
profile = [[0.0, 20.0], [0.5, 20.0], [0.51, 40.0]]
""", "<plate cell>")
    t1 = t0.copy()
    t1[:3, 3] += [0.0, 0.3, 0.0]
    seg = plan_move(robot, Move(Interpolation.LINEAR, t1, lin_spd=0.4), JointState(LINE_START))
    return PlannedReference(seg), cell, t0


def run_hybrid(robot: object, cell: object, reference: object, model: object | None = None):
    """A hybrid run with the cell's contact in the plant; ``run.extra`` holds per cycle
    ``f_n`` (sensor, N), ``lam`` (N), ``tau_n`` (n,) N·m, ``phi``/``phi_d`` (rad, planar law),
    ``e_t`` (m, tangential path error, 6-axis law)."""
    contact = PenaltyContact(robot, cell.contact_surface)
    sim = ServoSim(robot, ControlLaw.HYBRID, cell=cell, world=contact, model=model)
    law = sim.servo
    sim.probes = {
        "f_n": lambda: contact.normal_force, "lam": lambda: law.lam,
        "tau_n": lambda: law.tau_normal.copy(),
        "phi": lambda: getattr(law, "phi", 0.0), "phi_d": lambda: getattr(law, "phi_d", 0.0),
        "e_t": lambda: getattr(law, "tangent_error", 0.0),
    }
    try:
        return sim.run(reference, extra_s=0.2)
    finally:
        sim.close()


def hybrid_rows(arm2: object, puma: object, mass_error: float = 0.2) -> list[dict]:
    """Force and path errors of the seed's 2R on the circle (exact model and masses ×
    (1 + ``mass_error``)) and of the puma560 grinding pass."""
    rows = []
    reference = circle_reference(arm2)
    cell = circle_cell()
    cases = [("2R circle", None)]
    if mass_error:
        cases.append((f"2R circle, model mass x{1 + mass_error:g}", arm2.perturbed(1 + mass_error)))
    for label, model in cases:
        run = run_hybrid(arm2, cell, reference, model)
        moving = (run.t > 0.05) & (run.t < reference.duration)
        x = run.extra
        f = (x["f_n"] - x["lam"])[moving]
        d = np.array([cell.contact_surface.distance(arm2.fk(q)[:3, 3]) for q in run.q])
        work = float(np.sum(np.einsum("ij,ij->i", x["tau_n"], run.qd)) * run.profile.cycle_s)
        rows.append({
            "case": label, "force_max_n": np.abs(f).max(), "force_rms_n": np.sqrt(np.mean(f**2)),
            "constraint_max_mm": 1e3 * np.abs(d[moving]).max(),
            "path_max_mm": 1e3 * CIRCLE_RADIUS * np.abs(x["phi_d"] - x["phi"])[moving].max(),
            "normal_work_j": work, "faults": [f.describe() for f in run.faults],
            "realtime_factor": run.realtime_factor,
        })
    reference, cell, _ = grinding_case(puma)
    run = run_hybrid(puma, cell, reference)
    x = run.extra
    moving = (run.t > 0.05) & (run.t < reference.duration) & (np.abs(run.t - 0.53) > 0.05)
    f = (x["f_n"] - x["lam"])[moving]
    d = np.array([cell.contact_surface.distance(puma.fk(q)[:3, 3]) for q in run.q])
    work = float(np.sum(np.einsum("ij,ij->i", x["tau_n"], run.qd)) * run.profile.cycle_s)
    rows.append({
        "case": "puma560 grinding, 20->40 N step", "force_max_n": np.abs(f).max(),
        "force_rms_n": np.sqrt(np.mean(f**2)), "constraint_max_mm": 1e3 * np.abs(d[moving]).max(),
        "path_max_mm": 1e3 * x["e_t"][moving].max(), "normal_work_j": work,
        "faults": [f.describe() for f in run.faults], "realtime_factor": run.realtime_factor,
    })
    return rows


def fivebar_reference(robot: object):
    """Both actuated joints out by ±0.25 rad and back (cycloidal, 0.4 s strokes) from home."""
    from vrc.controller.servo import CycloidTrajectory

    return CycloidTrajectory(robot.home, np.array([0.25, -0.25]), np.array([0.4, 0.4]),
                             dwell=0.05)


def parallel_rows(robot: object, mass_error: float = 0.2) -> list[dict]:
    """The partitioned law on the five-bar: joint tracking, the passive joints' estimate against
    the plant's (back-dated by the encoders' 0.25 ms sample age) and the plant's loop drift,
    with the exact model and with masses × (1 + ``mass_error``)."""
    from vrc.controller.model.fivebar import PASSIVE, FiveBarPlant

    reference = fivebar_reference(robot)
    cases = [("parallel", None)]
    if mass_error:
        cases.append((f"parallel, model mass x{1 + mass_error:g}",
                      robot.perturbed(1.0 + mass_error)))
    rows = []
    for label, model in cases:
        plant = FiveBarPlant(robot, robot.home, 1.0 / 4000.0)
        sim = ServoSim(robot, ControlLaw.PARALLEL, plant=plant, model=model)
        sim.probes = {"q": lambda p=plant: p.q.copy(), "qd": lambda p=plant: p.qd.copy()}
        try:
            run = sim.run(reference, extra_s=0.1)
        finally:
            sim.close()
        back = run.extra["q"] - 0.25e-3 * run.extra["qd"]
        est = np.array([robot.full(th) for th in run.q])
        st = run.stats
        rows.append({
            "law": label, "rms_mrad": (1e3 * st.rms).tolist(), "max_mrad": (1e3 * st.max).tolist(),
            "passive_est_err_mrad": 1e3 * float(np.abs(est - back)[:, list(PASSIVE)].max()),
            "drift_um": 1e6 * plant.max_drift, "faults": [f.describe() for f in run.faults],
            "realtime_factor": run.realtime_factor,
        })
    return rows
