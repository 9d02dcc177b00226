"""The 2R arm against the closed forms printed in seed 001 (the oracle is the seed, not vrc).

Seed 001 ("Industrial robotics", Politecnico di Milano) prints for a 2R arm with masses m1, m2,
lengths a1, a2, centres of mass at l1, l2 and inertias I1, I2:

    B11 = m1 l1² + I1 + m2 a1² + m2 l2² + 2 m2 a1 l2 c2 + I2
    B12 = m2 l2² + m2 a1 l2 c2 + I2,   B22 = m2 l2² + I2
    C(q, q̇) q̇ = [−m2 a1 l2 s2 (2 q̇1 q̇2 + q̇2²),  m2 a1 l2 s2 q̇1²]
    g = [(m1 l1 + m2 a1) g c1 + m2 g l2 c12,  m2 g l2 c12]

(the slide's C matrix reads θ̇1 in entry (1,2); the product C q̇ that the Lagrangian gives, and
which is checked here, needs θ̇2 there — the first row's −2 m2 a1 l2 s2 θ̇2 q̇1 term plus
−m2 a1 l2 s2 θ̇2 q̇2). Forward, differential and inverse kinematics are the seed's formulas.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from vrc.controller.model import load_robot

# The parameters documented in controller/robots/planar2r.toml
M1, M2, A1, A2, L1, L2 = 5.0, 3.0, 0.5, 0.4, 0.25, 0.2
I1, I2 = M1 * A1**2 / 12, M2 * A2**2 / 12
G = 9.81


@pytest.fixture(scope="module")
def arm():
    return load_robot("planar2r")


def _states(n=200, seed=7):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-math.pi, math.pi, (n, 2)), rng.uniform(-3, 3, (n, 2)),
            rng.uniform(-10, 10, (n, 2)))


def test_mass_matrix_equals_seed_closed_form(arm):
    qs, _, _ = _states()
    for q in qs:
        c2 = math.cos(q[1])
        b11 = M1 * L1**2 + I1 + M2 * A1**2 + M2 * L2**2 + 2 * M2 * A1 * L2 * c2 + I2
        b12 = M2 * L2**2 + M2 * A1 * L2 * c2 + I2
        b22 = M2 * L2**2 + I2
        expected = np.array([[b11, b12], [b12, b22]]) + np.diag(arm.armature)
        np.testing.assert_allclose(arm.mass_matrix(q), expected, rtol=0, atol=1e-10)


def test_coriolis_and_gravity_equal_seed_closed_form(arm):
    qs, qds, _ = _states()
    for q, qd in zip(qs, qds, strict=True):
        h = M2 * A1 * L2 * math.sin(q[1])
        c_qd = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        g = np.array([(M1 * L1 + M2 * A1) * G * c1 + M2 * G * L2 * c12, M2 * G * L2 * c12])
        np.testing.assert_allclose(arm.coriolis_matrix(q, qd) @ qd, c_qd, rtol=0, atol=1e-10)
        np.testing.assert_allclose(arm.gravity(q), g, rtol=0, atol=1e-10)
        np.testing.assert_allclose(arm.rnea(q, qd, np.zeros(2)), c_qd + g, rtol=0, atol=1e-10)


def test_fk_and_jacobian_equal_seed_formulas(arm):
    qs, _, _ = _states()
    for q in qs:
        c1, s1 = math.cos(q[0]), math.sin(q[0])
        c12, s12 = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])
        pose = arm.fk(q)
        np.testing.assert_allclose(pose[:2, 3], [A1 * c1 + A2 * c12, A1 * s1 + A2 * s12],
                                   atol=1e-12)
        jac = np.array([[-A1 * s1 - A2 * s12, -A2 * s12], [A1 * c1 + A2 * c12, A2 * c12]])
        np.testing.assert_allclose(arm.jacobian(q)[:2], jac, atol=1e-12)


@pytest.mark.parametrize("elbow_sign", [+1.0, -1.0])
def test_ik_equals_seed_formulas_for_both_signs_of_s2(arm, elbow_sign):
    rng = np.random.default_rng(3)
    for _ in range(200):
        r = rng.uniform(abs(A1 - A2) + 1e-3, A1 + A2 - 1e-3)
        phi = rng.uniform(-math.pi, math.pi)
        px, py = r * math.cos(phi), r * math.sin(phi)
        c2 = (px**2 + py**2 - A1**2 - A2**2) / (2 * A1 * A2)
        s2 = elbow_sign * math.sqrt(1 - c2**2)
        c1 = ((A1 + A2 * c2) * px + A2 * s2 * py) / (px**2 + py**2)
        s1 = ((A1 + A2 * c2) * py - A2 * s2 * px) / (px**2 + py**2)
        expected = np.array([math.atan2(s1, c1), math.atan2(s2, c2)])
        pose = np.eye(4)
        pose[:2, 3] = px, py
        q = arm.ik(pose, "E" if elbow_sign < 0 else "")
        np.testing.assert_allclose(q, expected, atol=1e-10)
        assert arm.config_of(q) == ("E" if elbow_sign < 0 else "")
