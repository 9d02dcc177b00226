"""The five-bar under the seed's partitioned law through the whole lock-step stack (law → CANopen
master with two drives, for the actuated joints only → CAN FD 1 kHz → drives → the closed-chain
plant that integrates the passive joints with Baumgarte stabilisation):

* tracking of the actuated joints (table printed), and with 20 % mass error bounded;
* the law's passive joints, estimated by direct kinematics from the measured actuated ones,
  equal the plant's integrated ones to within the encoders' sample age;
* the loop-closure drift of the plant stays bounded (micrometres);
* a program drawing a square runs; a target at a parallel singularity is refused at its MOVE
  with `file:line:col` (exit 1).
"""

from __future__ import annotations

import numpy as np
import pytest
from vrc.controller.model import load_robot
from vrc.controller.model.fivebar import ACTUATED, PASSIVE, FiveBarPlant
from vrc.controller.servo import ControlLaw, CycloidTrajectory
from vrc.controller.sim import ServoSim
from vrc.controller.unit import ControlUnit, RunOptions

from tests.integration.conftest import PROGRAMS, run_vrc


@pytest.fixture(scope="module")
def fb():
    return load_robot("fivebar")


def _run(fb, model=None):
    ref = CycloidTrajectory(fb.home, np.array([0.25, -0.25]), np.array([0.4, 0.4]), dwell=0.05)
    plant = FiveBarPlant(fb, fb.home, 1.0 / 4000.0)
    sim = ServoSim(fb, ControlLaw.PARALLEL, plant=plant, model=model)
    sim.probes = {"q": lambda: plant.q.copy(), "qd": lambda: plant.qd.copy()}
    try:
        run = sim.run(ref, extra_s=0.1)
    finally:
        sim.close()
    assert run.faults == ()
    assert len(sim.params) == 2  # drives for the two actuated joints only
    return run, plant


@pytest.fixture(scope="module")
def exact(fb):
    return _run(fb)


def test_partitioned_law_tracks_and_estimates_the_passive_joints(fb, exact):
    run, _ = exact
    st = run.stats
    print(f"\nfivebar, partitioned law, 1 kHz CAN FD: {'':8}{'J1':>10}{'J2':>10}  (mrad)")
    print(f"{'rms':<44}{1e3 * st.rms[0]:10.4f}{1e3 * st.rms[1]:10.4f}")
    print(f"{'max':<44}{1e3 * st.max[0]:10.4f}{1e3 * st.max[1]:10.4f}")
    assert st.max_all < 2e-4
    # the estimate from the measured actuated joints (what the law uses) against the plant's
    # integrated passive joints at the same cycle; the encoders are read one inner step
    # (0.25 ms) before the SYNC, so the plant is compared back-dated by that step
    true_q, true_qd = run.extra["q"], run.extra["qd"]
    back = true_q - 0.25e-3 * true_qd
    est = np.array([fb.full(th) for th in run.q])
    np.testing.assert_allclose(est[:, list(ACTUATED)], back[:, list(ACTUATED)], atol=1e-5)
    assert np.max(np.abs(est[:, list(PASSIVE)] - back[:, list(PASSIVE)])) < 2e-5
    assert np.ptp(true_q[:, 1]) > 0.1  # the passive joints really moved


def test_loop_closure_drift_stays_bounded(fb, exact):
    run, plant = exact
    eta = np.array([np.abs(fb.constraint(q)).max() for q in run.extra["q"]])
    assert eta.max() < 1e-5 and plant.max_drift < 1e-5
    assert eta[-1] < 1e-7  # and it decays at rest (Baumgarte)


def test_twenty_percent_mass_error_stays_bounded(fb, exact):
    model = fb.perturbed(1.2)
    run, _ = _run(fb, model=model)
    assert exact[0].stats.max_all < run.stats.max_all < 5e-3
    # At rest the law's gravity is 20 % too large and nothing integrates it away: the arm
    # settles where M̂_r K_p e = g_r − ĝ_r (reduced to θ; the static balance of the law).
    theta = run.q_ref[-1]
    e_star = np.linalg.solve(model.mass_matrix(theta) * fb.gains.ct_kp,
                             fb.gravity(theta) - model.gravity(theta))
    assert np.abs(e_star).max() > 1e-3
    np.testing.assert_allclose(run.error[-1], e_star, rtol=0.3)


def test_square_program_and_a_singular_target(tmp_path):
    pdl = PROGRAMS / "square5.pdl"
    opts = RunOptions(program=pdl, robot="fivebar", control="parallel",
                      vars_file=pdl.with_suffix(".var"))
    unit = ControlUnit(opts, write=lambda text: None)
    unit.load(pdl, opts.vars_file)
    summary = unit.run()
    assert summary.exit_code == 0, summary.message
    assert summary.max_tcp_path_error_mm < 0.5 and summary.max_arrival_error_mm < 0.2
    assert "loop-closure drift" in summary.task_report and "type 2" in summary.task_report
    assert len(summary.peak_torque_nm) == 2
    # P at the middle of the knees' chord when the distal links are aligned: a type-2 pose
    bad = tmp_path / "singular.pdl"
    bad.write_text("PROGRAM singular\nBEGIN\n  MOVE LINEAR TO POS(0, 165.9, 0, 0, 0, 0, '')\n"
                   "END singular\n", encoding="utf-8")
    proc = run_vrc("run", str(bad), "--robot", "fivebar", "--control", "parallel")
    assert proc.returncode == 1
    assert f"{bad}:3:" in proc.stderr and "parallel (type 2) singularity" in proc.stderr
    assert "Traceback" not in proc.stderr
