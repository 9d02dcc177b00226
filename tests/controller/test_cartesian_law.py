"""Seed 000's Cartesian law and Khatib's repulsion, algebra only (no bus): the law's torque equals
the seed's Jᵀ (M_x F' + C_x + G_x) written out, the kinematic pieces match finite differences and
an independent rotation library, the damped inverse is the pseudo-inverse away from singularities
and bounded at them, and the repulsive torque is the negative gradient of its potential."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from vrc.controller.cell import parse_cell
from vrc.controller.model import load_robot
from vrc.controller.servo import JointFeedback, JointReference
from vrc.controller.servo.cartesian import (
    CartesianLaw,
    damped_inverse,
    operational_space_terms,
    pose_error,
)
from vrc.controller.servo.laws import FrictionCompensation
from vrc.controller.servo.repulsion import ObstacleRepulsion

RNG = np.random.default_rng(11)


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def arm2():
    return load_robot("planar2r")


def _state(robot):
    q = robot.home + RNG.uniform(-0.4, 0.4, robot.dof)
    return q, RNG.uniform(-0.5, 0.5, robot.dof), RNG.uniform(-1.0, 1.0, robot.dof)


@pytest.mark.parametrize("name", ["puma", "arm2"])
def test_law_is_the_seeds_operational_space_formula(name, request):
    robot = request.getfixturevalue(name)
    law = CartesianLaw(robot, robot.cartesian, friction=FrictionCompensation.NONE)
    rows = tuple(robot.cartesian.task)
    for _ in range(5):
        q, qd, qdd = _state(robot)
        ref = JointReference(q + RNG.uniform(-0.01, 0.01, robot.dof), qd + 0.1, qdd)
        fb = JointFeedback(q, qd)
        cmd = law.update(ref, fb)
        # F' = ẍ_d + K_v ė + K_p e from the law's own error terms, then the seed's formulas
        rhs, _, _ = law.task_acceleration(ref, fb, robot.jacobian(q))
        f_prime = rhs + robot.jdot_qd(q, qd)[list(rows)]
        mx, cx, gx = operational_space_terms(robot, q, qd, rows)
        tau_seed = robot.jacobian(q)[list(rows)].T @ (mx @ f_prime + cx + gx)
        np.testing.assert_allclose(cmd.torque, tau_seed, rtol=1e-9, atol=1e-9)
        # and the seed's M_x is J⁻ᵀ M J⁻¹ indeed: M_x ẍ for ẍ = J q̈ equals J⁻ᵀ M q̈
        jac = robot.jacobian(q)[list(rows)]
        np.testing.assert_allclose(mx @ (jac @ qdd), np.linalg.solve(jac.T, robot.mass_matrix(q)
                                                                      @ qdd), rtol=1e-9)


def test_jdot_qd_is_the_time_derivative_of_the_jacobian_along_the_motion(puma):
    q, qd, _ = _state(puma)
    h = 1e-6
    jd = (puma.jacobian(q + h * qd) - puma.jacobian(q - h * qd)) / (2 * h)
    # the classical acceleration's linear part is d/dt (J_v q̇); the angular part is J̇_ω q̇
    np.testing.assert_allclose(puma.jdot_qd(q, qd), jd @ qd, atol=1e-6)


def test_point_jacobian_matches_finite_differences_of_the_link_points(puma):
    q, _, _ = _state(puma)
    pts = puma.link_points(q)
    h = 1e-7
    for link in range(1, len(pts)):
        point = 0.3 * pts[link - 1] + 0.7 * pts[link]
        jac = puma.point_jacobian(q, link, point)
        fd = np.empty((3, puma.dof))
        for j in range(puma.dof):
            dq = np.zeros(puma.dof)
            dq[j] = h
            up, dn = puma.link_points(q + dq), puma.link_points(q - dq)
            fd[:, j] = ((0.3 * up[link - 1] + 0.7 * up[link])
                        - (0.3 * dn[link - 1] + 0.7 * dn[link])) / (2 * h)
        np.testing.assert_allclose(jac, fd, atol=1e-6)
    np.testing.assert_allclose(pts[-1], puma.fk(q)[:3, 3])


def test_orientation_error_is_the_rotation_vector_on_so3():
    for _ in range(10):
        r_act = Rotation.random(random_state=RNG)
        r_des = Rotation.from_rotvec(RNG.uniform(-1, 1, 3)) * r_act
        t_des, t_act = np.eye(4), np.eye(4)
        t_des[:3, :3], t_act[:3, :3] = r_des.as_matrix(), r_act.as_matrix()
        t_des[:3, 3] = [0.1, 0.2, 0.3]
        e = pose_error(t_des, t_act)
        np.testing.assert_allclose(e[:3], [0.1, 0.2, 0.3])
        np.testing.assert_allclose(e[3:], (r_des * r_act.inv()).as_rotvec(), atol=1e-9)


def test_damped_inverse_is_the_pseudo_inverse_away_from_singularities_and_bounded_at_them():
    jac = RNG.uniform(-1, 1, (6, 6)) + 3 * np.eye(6)
    inv, sigma, damped = damped_inverse(jac, 0.02, 0.05)
    assert not damped and sigma <= np.linalg.svd(jac, compute_uv=False)[-1]
    np.testing.assert_allclose(inv, np.linalg.pinv(jac), atol=1e-10)
    u, s, vt = np.linalg.svd(jac)
    for smallest in (1e-2, 1e-5, 0.0):
        s2 = s.copy()
        s2[-1] = smallest
        singular = (u * s2) @ vt
        inv, sigma, damped = damped_inverse(singular, 0.02, 0.05)
        assert damped and sigma == pytest.approx(smallest, abs=1e-12)
        # ‖J#‖ ≤ 1/(2λ) at most where λ² = (1 − (σ/σ₀)²) λ_max² ; always finite
        lam = np.sqrt((1 - (smallest / 0.02) ** 2) * 0.05**2)
        assert np.linalg.norm(inv, 2) <= max(1 / (2 * lam), 1 / s[-2]) + 1e-9


def test_repulsive_torque_is_minus_the_gradient_of_the_potential(puma):
    q0 = np.array([0.0, 0.6, -2.2, 0.0, -0.8, 0.0])
    c = puma.fk(q0)[:3, 3] * 1000 + [60.0, 20.0, 0.0]
    cell = parse_cell(f'[[obstacle]]\nname="b"\nkind="sphere"\ncenter=[{c[0]},{c[1]},{c[2]}]\n'
                      'radius=20.0\n')
    k, n, rho0, radius = 0.05, 2.0, 0.1, 0.02
    rep = ObstacleRepulsion(puma, cell.obstacles, k, n, rho0, radius)
    r0 = rep.clearance(q0).distance
    assert 0 < r0 < rho0

    def potential(q):
        # Σ over link–obstacle pairs within ρ₀ of U(r) = K (r^{1−n}/(n−1) + r/ρ₀ⁿ) + const,
        # dU/dr = −K (r^{−n} − ρ₀^{−n}): Khatib's F_r = Σ K/rⁿ with the cut-off
        rs = [c.distance for c in rep.pair_clearances(q) if c.distance < rho0]
        return sum(k * (r ** (1 - n) / (n - 1) + r * rho0**-n) for r in rs)

    h = 1e-7
    grad = np.array([(potential(q0 + h * e) - potential(q0 - h * e)) / (2 * h)
                     for e in np.eye(puma.dof)])
    tau = rep.torque(q0)
    assert np.linalg.norm(tau) > 1.0
    np.testing.assert_allclose(tau, -grad, rtol=1e-4, atol=1e-6)
    assert rep.last.distance == pytest.approx(r0)
    # beyond the cut-off nothing acts
    far = ObstacleRepulsion(puma, cell.obstacles, k, n, r0 * 0.5, radius)
    assert not far.torque(q0).any()
