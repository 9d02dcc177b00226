"""The five-bar robot kind: closed-form direct and inverse kinematics in every mode against each
other and against the loop closure, the Jacobian against finite differences, both kinds of
singularity, the constrained dynamics against energy conservation (scipy integration), and the
partitioned law's algebra (A τ = M τ' + B, then q̈ = τ' on the model)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from vrc.controller.errors import UnreachableError
from vrc.controller.model import load_robot
from vrc.controller.model.fivebar import ACTUATED, PASSIVE
from vrc.controller.servo import JointFeedback, JointReference
from vrc.controller.servo.parallel import ParallelLaw, partitioned_terms

RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def fb():
    return load_robot("fivebar")


def _pose(x, y):
    t = np.eye(4)
    t[:2, 3] = [x, y]
    return t


def test_ik_and_dk_invert_each_other_in_every_working_mode(fb):
    for cnfg in ("", "K1", "K2", "K1 K2"):
        for _ in range(5):
            target = _pose(RNG.uniform(-0.12, 0.12), RNG.uniform(0.35, 0.55))
            try:
                theta = fb.ik(target, cnfg)
            except UnreachableError as exc:  # joint limits / singular: said why
                assert "five-bar" in str(exc)
                continue
            np.testing.assert_allclose(fb.fk(theta)[:2, 3], target[:2, 3], atol=1e-12)
            assert fb.config_of(theta) == cnfg
            q = fb.full(theta)
            np.testing.assert_allclose(fb.constraint(q), 0.0, atol=1e-12)  # η(θ, φ) = 0
    # the other assembly mode is refused with the reason
    with pytest.raises(UnreachableError, match="assembly"):
        fb.ik(_pose(0.0, 0.45), "A")


def test_two_assembly_modes_close_the_same_loop(fb):
    theta = fb.home
    up, down = fb.direct(theta, ""), fb.direct(theta, "A")
    assert up[1] > down[1]
    for mode in ("", "A"):
        np.testing.assert_allclose(fb.constraint(fb.full(theta, mode)), 0.0, atol=1e-12)


def test_jacobian_and_passive_rates_match_finite_differences(fb):
    theta = fb.home + RNG.uniform(-0.2, 0.2, 2)
    h = 1e-7
    jac = fb.jacobian(theta)
    fd = np.array([(fb.fk(theta + h * e)[:2, 3] - fb.fk(theta - h * e)[:2, 3]) / (2 * h)
                   for e in np.eye(2)]).T
    np.testing.assert_allclose(jac[:2], fd, atol=1e-7)
    # K θ̇ + K* φ̇ = 0: the passive rates from the actuated ones, against DK differences
    rate = RNG.uniform(-1, 1, 2)
    q, qd = fb.estimate(theta, rate)
    dq = (fb.full(theta + h * rate) - fb.full(theta - h * rate)) / (2 * h)
    np.testing.assert_allclose(qd, dq, atol=1e-6)
    np.testing.assert_allclose(fb.psi(q) @ qd, 0.0, atol=1e-12)


def test_both_singularity_kinds_are_detected_and_refused(fb):
    # type 1 (serial): leg 1 stretched, P at l1 + l2 from A1 — the workspace boundary
    a1 = np.array([-fb.d / 2, 0.0])
    direction = np.array([np.cos(1.3), np.sin(1.3)])
    with pytest.raises(UnreachableError, match=r"serial|reach"):
        fb.ik(_pose(*(a1 + (fb.l1 + fb.l2 - 1e-6) * direction)))
    # type 2 (parallel): the distal links aligned, B1, P, B2 collinear — move the knees apart
    # symmetrically (θ = (π − s, s)) until |B1B2| = 2 l2: P is then their midpoint
    from scipy.optimize import brentq

    def gap(s):
        k1, k2 = fb.knees(np.array([np.pi - s, s]))
        return np.linalg.norm(k2 - k1) - 2 * fb.l2

    s = brentq(gap, 0.3, 1.2) + 1e-9
    k1, k2 = fb.knees(np.array([np.pi - s, s]))
    _, type2 = fb.singularity(fb.full(np.array([np.pi - s, s])))
    assert abs(type2) < 1e-4  # (h grows as the square root of the distance to it)
    with pytest.raises(UnreachableError, match="parallel"):
        fb.ik(_pose(*(0.5 * (k1 + k2) + [0.0, 1e-4])))
    # and a regular pose is neither
    t1, t2 = fb.singularity(fb.full(fb.home))
    assert abs(t1) > 0.05 and abs(t2) > 0.05


def test_constrained_dynamics_conserve_energy_and_the_loop(fb):
    q0 = fb.full(fb.home + np.array([0.2, -0.1]))

    def rhs(t, x):
        q, qd = x[:4], x[4:]
        # τ cancels the motors' friction: a conservative mechanism under gravity
        return np.concatenate([qd, fb.constrained_acceleration(q, qd, fb.friction(qd[[0, 2]]))])

    sol = solve_ivp(rhs, (0.0, 0.4), np.concatenate([q0, np.zeros(4)]), rtol=1e-10, atol=1e-12)
    energy = [0.5 * x[4:] @ fb.full_mass_matrix(x[:4]) @ x[4:]
              + pin.computePotentialEnergy(fb.model, fb.data, x[:4]) for x in sol.y.T]
    assert np.ptp([x[0] for x in sol.y.T]) > 0.05  # it really swung
    assert np.ptp(energy) < 1e-6
    assert max(np.abs(fb.constraint(x[:4])).max() for x in sol.y.T) < 1e-8


def test_partitioned_law_makes_the_model_accelerate_as_tau_prime(fb):
    law = ParallelLaw(fb)
    theta, rate = fb.home + 0.1, np.array([0.4, -0.3])
    ref = JointReference(theta + 0.01, rate + 0.1, np.array([1.0, -2.0]))
    cmd = law.update(ref, JointFeedback(theta, rate))
    q, qd = fb.estimate(theta, rate)
    m, a, b, _ = partitioned_terms(fb, q, qd)
    assert np.linalg.matrix_rank(a) == 2  # 4 × 2: not square, the seed's pseudo-inverse
    qdd = fb.constrained_acceleration(q, qd, cmd.torque)
    expect = ref.qdd + law.kv * (ref.qd - rate) + law.kp * (ref.q - theta)
    np.testing.assert_allclose(qdd[list(ACTUATED)], expect, rtol=1e-8, atol=1e-8)
    # the seed's form: M q̈ + B = A τ holds for the chain's own acceleration
    np.testing.assert_allclose(m @ qdd + b, a @ cmd.torque, atol=1e-9)
    np.testing.assert_allclose(law.q_est[list(PASSIVE)], fb.full(theta)[list(PASSIVE)])


def test_bad_fivebar_file_names_field_and_value(tmp_path):
    from vrc.controller.errors import RobotFileError
    from vrc.controller.model import BUILTIN_DIR

    text = (BUILTIN_DIR / "fivebar.toml").read_text()
    bad = tmp_path / "fb.toml"
    bad.write_text(text.replace("distal = 0.4", "distal = -0.4"))
    with pytest.raises(RobotFileError, match=r"geometry\.distal.*-0\.4"):
        load_robot(bad)
