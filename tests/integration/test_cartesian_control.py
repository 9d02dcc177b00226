"""Seed 000's Cartesian law on puma560 through the whole lock-step stack (law → CANopen master →
CAN FD at 1 kHz → emulated CiA 402 drives → plant), on a planned MOVE LINEAR:

* with an exact model the Cartesian error obeys ë + K_v ė + K_p e = 0: from an initial offset it
  follows e0 (1 + ω t) e^{−ω t} (K_p = ω², K_v = 2ω) while the arm moves along the line;
* its Cartesian error is of the order of computed torque's on the same move (table printed);
* (Khatib's repulsion around an obstacle: tests/integration/test_task_programs.py, transfer);
* with 20 % mass error in the controller's model the error stays bounded.
"""

from __future__ import annotations

import numpy as np
import pytest
from vrc.controller.model import load_robot
from vrc.controller.servo import ControlLaw
from vrc.controller.servo.cartesian import pose_error
from vrc.controller.servo.reference import PlannedReference
from vrc.controller.sim import ServoSim
from vrc.planner import Interpolation, JointState, Move, plan_move

Q0 = np.array([0.0, 0.6, -2.2, 0.0, -0.8, 0.0])
SHIFT = np.array([0.0, 0.35, -0.1])  # m: the straight move of the tool


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def line(puma):
    t0 = puma.fk(Q0)
    t1 = t0.copy()
    t1[:3, 3] += SHIFT
    seg = plan_move(puma, Move(Interpolation.LINEAR, t1, lin_spd=0.6), JointState(Q0))
    return PlannedReference(seg), t0, t1


def _run(robot, law, reference, q0=None, extra_s=0.3, **kw):
    sim = ServoSim(robot, law, **kw)
    try:
        if q0 is not None:
            sim.start(q0)
        return sim.run(reference, extra_s=extra_s), sim.servo
    finally:
        sim.close()


def cartesian_error(robot, run):
    """(k, 6) [p_d − p; log(R_d Rᵀ)] of the traced reference and measured joints."""
    return np.array([pose_error(robot.fk(a), robot.fk(b)) for a, b in zip(run.q_ref, run.q,
                                                                           strict=True)])


def test_cartesian_error_follows_the_closed_form_of_the_error_equation(puma, line):
    reference, _, _ = line
    spec = puma.cartesian
    kp, kv = np.asarray(spec.kp), np.asarray(spec.kv)
    omega = np.sqrt(kp)
    np.testing.assert_allclose(kv, 2 * omega)  # critically damped gains in the robot file
    # The seed's premise is an exact compensation: plant and model without friction (Coulomb
    # friction at q̇ → 0 is not compensable exactly), as for computed torque.
    smooth = puma.frictionless()
    offset = 0.004 * np.array([1, -1, 1, -1, 1, -1])
    run, law = _run(puma, ControlLaw.CARTESIAN, reference, q0=Q0 - offset, plant=smooth,
                    model=smooth)
    assert run.faults == ()
    e = cartesian_error(puma, run)
    e0 = e[0]
    assert np.linalg.norm(e0[:3]) > 2e-3  # millimetres off at the start
    t = np.maximum(run.t - run.profile.cycle_s, 0.0)[:, None]  # the first set-point acts at k = 1
    predicted = e0 * (1 + omega * t) * np.exp(-omega * t)
    scale = np.abs(e0).max()
    assert np.max(np.abs(e - predicted)) < 0.05 * scale
    # the reference moved meanwhile: the decay happened during the straight-line motion
    assert reference.duration > 0.5 and law.report.damped_cycles == 0


@pytest.fixture(scope="module")
def table(puma, line):
    reference, _, _ = line
    rows = {}
    for law in (ControlLaw.COMPUTED_TORQUE, ControlLaw.CARTESIAN):
        run, _ = _run(puma, law, reference)
        assert run.faults == ()
        e = cartesian_error(puma, run)
        pos, rot = np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)
        rows[law] = {"max_mm": 1e3 * pos.max(), "rms_mm": 1e3 * np.sqrt(np.mean(pos**2)),
                     "max_mrad": 1e3 * rot.max(), "rms_mrad": 1e3 * np.sqrt(np.mean(rot**2))}
    print("\nLINEAR 350 mm move, puma560, 1 kHz CAN FD: Cartesian error")
    print(f"{'law':<18}{'max mm':>10}{'rms mm':>10}{'max mrad':>10}{'rms mrad':>10}")
    for law, r in rows.items():
        print(f"{law.value:<18}{r['max_mm']:10.4f}{r['rms_mm']:10.4f}{r['max_mrad']:10.4f}"
              f"{r['rms_mrad']:10.4f}")
    return rows


def test_cartesian_law_tracks_the_line_like_computed_torque(table):
    ct, cart = table[ControlLaw.COMPUTED_TORQUE], table[ControlLaw.CARTESIAN]
    # Both model-based laws with the same bandwidth: sub-millimetre, and within a factor 3.
    assert cart["max_mm"] < 0.5 and cart["max_mrad"] < 2.0
    assert cart["max_mm"] < 3 * ct["max_mm"] + 0.01


def test_twenty_percent_mass_error_stays_bounded(puma, line, table):
    reference, _, _ = line
    run, _ = _run(puma, ControlLaw.CARTESIAN, reference, model=puma.perturbed(1.2))
    assert run.faults == ()
    pos = np.linalg.norm(cartesian_error(puma, run)[:, :3], axis=1)
    exact = table[ControlLaw.CARTESIAN]["max_mm"]
    assert exact < 1e3 * pos.max() < 5.0
    # At rest the 20 % gravity excess leaves an offset (no integral action, like computed
    # torque): bounded and not growing.
    tail = pos[-100:]
    assert np.all(np.diff(tail) <= 1e-7) and tail[-1] < 1e-3
