"""PUMA 560 against the values published with the Robotics Toolbox.

Sources (values computed by the toolbox, independent of vrc and of Pinocchio):
- Robotics Toolbox for Python, tests/test_DHRobot.py (``test_gravload``, ``test_inertia``,
  ``test_coriolis``, ``test_itorque``), "numbers come from MATLAB", at the nominal pose
  qn = [0, π/4, π, 0, π/4, 0]: gravload(qn) = [0, 31.6399, 6.0351, 0, 0.0283, 0]; inertia(qn)
  (diagonal 3.6594, 4.4137, 0.9378, 0.1925, 0.1713, 0.1941, motor inertia included);
  itorque(qn, [1, 2, 3, 1, 2, 3]) = [3.1500, 9.4805, 3.6189, 0.1901, 0.3519, 0.5823].
- MATLAB Robotics Toolbox 10 output quoted in P. Corke, "Robotics, Vision and Control"
  (§9.2, mdl_puma560): gravload(qz) = [0, 37.4837, 0.2489, 0, 0, 0] at the zero pose.
- MATLAB Robotics Toolbox output for q = [1 2 3 4 5 6] reproduced in the CSDN tutorial
  https://blog.csdn.net/zjh2883/article/details/136425141: gravload = [0.0000 -7.9683 8.4581
  -0.0197 0.0027 0]; inertia diagonal [2.6152 4.3038 0.9366 0.1926 0.1713 0.1941].
All printed to 4 decimals, so the tolerance is 5e-5.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from vrc.controller.model import load_robot

QN = np.array([0.0, math.pi / 4, math.pi, 0.0, math.pi / 4, 0.0])
TOL = 5e-5


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


def test_gravity_at_zero_pose(puma):
    np.testing.assert_allclose(puma.gravity(np.zeros(6)), [0, 37.4837, 0.2489, 0, 0, 0], atol=TOL)


def test_gravity_at_nominal_pose(puma):
    np.testing.assert_allclose(puma.gravity(QN), [0, 31.6399, 6.0351, 0, 0.0283, 0], atol=TOL)


def test_gravity_and_inertia_diagonal_at_q_123456(puma):
    q = np.arange(1.0, 7.0)
    np.testing.assert_allclose(puma.gravity(q), [0, -7.9683, 8.4581, -0.0197, 0.0027, 0],
                               atol=TOL)
    np.testing.assert_allclose(np.diag(puma.mass_matrix(q)),
                               [2.6152, 4.3038, 0.9366, 0.1926, 0.1713, 0.1941], atol=TOL)


def test_mass_matrix_at_nominal_pose(puma):
    published = np.array([
        [3.6594, -0.4044, 0.1006, -0.0025, 0.0000, -0.0000],
        [-0.4044, 4.4137, 0.3509, 0.0000, 0.0024, 0.0000],
        [0.1006, 0.3509, 0.9378, 0.0000, 0.0015, 0.0000],
        [-0.0025, 0.0000, 0.0000, 0.1925, 0.0000, 0.0000],
        [0.0000, 0.0024, 0.0015, 0.0000, 0.1713, 0.0000],
        [-0.0000, 0.0000, 0.0000, 0.0000, 0.0000, 0.1941],
    ])
    np.testing.assert_allclose(puma.mass_matrix(QN), published, atol=TOL)
    qdd = np.array([1.0, 2, 3, 1, 2, 3])
    np.testing.assert_allclose(puma.mass_matrix(QN) @ qdd,
                               [3.1500, 9.4805, 3.6189, 0.1901, 0.3519, 0.5823], atol=TOL)


def test_coriolis_matrix_at_nominal_pose(puma):
    published = np.array([
        [-0.1735, -2.0494, -0.1178, -0.0002, -0.0045, 0.0001],
        [0.6274, 1.1572, 1.9287, -0.0015, -0.0003, -0.0000],
        [-0.3608, -0.7734, -0.0018, -0.0009, -0.0064, -0.0000],
        [0.0011, 0.0005, -0.0001, 0.0002, 0.0002, -0.0001],
        [-0.0002, 0.0028, 0.0046, -0.0002, -0.0000, -0.0000],
        [0.0001, 0.0000, 0.0000, 0.0000, 0.0000, 0],
    ])
    qd = np.array([1.0, 2, 3, 1, 2, 3])
    np.testing.assert_allclose(puma.coriolis_matrix(QN, qd), published, atol=TOL)


def test_motor_friction_reflected_to_the_joint(puma):
    # Robotics Toolbox test_jointdynamics: joint 1 sees B·G² viscous friction = 1.48e-3·62.6111²
    qd = np.zeros(6)
    qd[0] = 1.0
    expected = 1.48e-3 * 62.6111**2 + 0.395 * 62.6111  # viscous + Coulomb (+ direction)
    assert puma.friction(qd)[0] == pytest.approx(expected, rel=1e-9)
