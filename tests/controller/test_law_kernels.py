"""The compiled joint-space laws (controller/servo/law_kernels.py) against Pinocchio and against the
Python laws over Pinocchio: RNEA, CRBA and gravity of every shipped serial robot at random states
to 1e-10, the power balance of the rigid-body dynamics with a finite-difference Ḃ, and every law
(all friction modes, with the state extrapolation of the torque laws) to 1e-10."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from vrc.controller.model import builtin_names, load_robot
from vrc.controller.servo import (
    ComputedTorqueLaw,
    FrictionCompensation,
    JointFeedback,
    JointReference,
    PdGravityLaw,
    ServoError,
    make_law,
)
from vrc.controller.servo.delay import predict_state
from vrc.controller.servo.laws import FeedforwardLaw

K = pytest.importorskip("vrc.controller.servo.law_kernels")
if not K.AVAILABLE:
    pytest.skip("numba not available", allow_module_level=True)

SERIAL = [name for name in builtin_names() if load_robot(name).serial_chain() is not None]


def _close(a, b):
    np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)


def _states(robot, rng, k=12):
    """k random (q, q̇, q̈) over (beyond) the joint ranges, at speeds up to the limits."""
    for _ in range(k):
        q = rng.uniform(robot.q_min - 0.5, robot.q_max + 0.5)
        qd = rng.uniform(-1, 1, robot.dof) * robot.qd_max
        qdd = rng.uniform(-1, 1, robot.dof) * robot.qdd_max
        yield q, qd, qdd


def _models(name):
    robot = load_robot(name)
    # the controller's model may differ from the plant: heavier links and a payload
    return [robot, robot.perturbed(1.2).with_payload(3.0, (0.01, -0.02, 0.05))]


def test_every_shipped_serial_robot_offers_its_chain():
    assert {"puma560", "industrial6", "planar2r"} <= set(SERIAL)


@pytest.mark.parametrize("name", SERIAL)
def test_rnea_mass_matrix_gravity_friction_equal_pinocchio(name):
    rng = np.random.default_rng(12)
    for robot in _models(name):
        n = robot.dof
        cfg, body, coef = K.pack(robot.serial_chain(), K.LAW_COMPUTED_TORQUE)
        ws, _ = K.workspace(n)
        g = cfg[K.CFG_GX], cfg[K.CFG_GY], cfg[K.CFG_GZ]
        tau, diag, m = np.empty(n), np.empty(n), np.empty((n, n))
        for q, qd, qdd in _states(robot, rng):
            K.rnea_into(q, qd, qdd, body, *g, ws, tau)
            _close(tau, robot.rnea(q, qd, qdd))
            K.mass_matrix_into(q, body, coef[K.C_ARM], ws, m)
            _close(m, robot.mass_matrix(q))
            K.mass_diag_into(q, body, coef[K.C_ARM], ws, diag)
            _close(diag, np.diagonal(robot.mass_matrix(q)))
            K.gravity_into(q, body, *g, ws, np.zeros(n), tau)
            _close(tau, robot.gravity(q))
            for v in (qd, qd * 1e-3):  # in and near the Coulomb smoothing band
                tau[:] = 0.0
                K.friction_add(v, coef, cfg[K.CFG_INV_EPS], tau)
                _close(tau, robot.friction(v))


@pytest.mark.parametrize("name", SERIAL)
def test_rnea_balances_power_with_a_finite_difference_mass_matrix(name):
    # q̇ᵀ(τ(q, q̇, q̈) − g(q)) = q̇ᵀ B q̈ + ½ q̇ᵀ Ḃ q̇ (Ḃ − 2C skew): the Coriolis terms of the
    # RNEA checked against the kernel's own B(q) differentiated along q̇ (central difference).
    robot = load_robot(name)
    n = robot.dof
    cfg, body, _ = K.pack(robot.serial_chain(), K.LAW_COMPUTED_TORQUE)
    ws, _ = K.workspace(n)
    g3 = cfg[K.CFG_GX], cfg[K.CFG_GY], cfg[K.CFG_GZ]
    no_rotor = np.zeros(n)  # RNEA is the rigid body alone
    tau, grav, m_p, m_m, m = (np.empty(n), np.empty(n), np.empty((n, n)), np.empty((n, n)),
                              np.empty((n, n)))
    h = 1e-6
    for q, qd, qdd in _states(robot, np.random.default_rng(3), 6):
        K.rnea_into(q, qd, qdd, body, *g3, ws, tau)
        K.gravity_into(q, body, *g3, ws, np.zeros(n), grav)
        K.mass_matrix_into(q, body, no_rotor, ws, m)
        K.mass_matrix_into(q + h * qd, body, no_rotor, ws, m_p)
        K.mass_matrix_into(q - h * qd, body, no_rotor, ws, m_m)
        b_dot = (m_p - m_m) / (2 * h)
        power = qd @ (tau - grav)
        expected = qd @ m @ qdd + 0.5 * qd @ b_dot @ qd
        assert power == pytest.approx(expected, rel=1e-6, abs=1e-6 * np.abs(qd @ m @ qdd))


def _random_cycle(robot, rng):
    ref = JointReference(rng.uniform(robot.q_min, robot.q_max),
                         rng.uniform(-0.5, 0.5, robot.dof) * robot.qd_max,
                         rng.uniform(-0.5, 0.5, robot.dof) * robot.qdd_max)
    # tracking errors up to a few mrad and 0.1 rad/s, some at rest (Coulomb band)
    fb = JointFeedback(ref.q + rng.normal(0, 3e-3, robot.dof),
                       ref.qd * rng.choice([0.0, 1.0], robot.dof)
                       + rng.normal(0, 0.1, robot.dof) * rng.choice([1e-3, 1.0], robot.dof))
    return ref, fb


def _laws(model, gains, compiled):
    for mode in FrictionCompensation:
        yield ComputedTorqueLaw(model, gains.ct_kp, gains.ct_kd, friction=mode, compiled=compiled)
        for gravity in (True, False):
            yield PdGravityLaw(model, gains.pd_kp, gains.pd_kd, gravity=gravity, friction=mode,
                               compiled=compiled)
    yield FeedforwardLaw(model, compiled=compiled)


@pytest.mark.parametrize("name", SERIAL)
def test_every_law_kernel_equals_the_python_law(name):
    rng = np.random.default_rng(7)
    robot = load_robot(name)
    model = robot.perturbed(1.2)  # the law's own model, not the plant's
    lead = 1.5e-3 + 2e-4
    pairs = list(zip(_laws(model, robot.gains, True), _laws(model, robot.gains, False),
                     strict=True))
    for fast, ref_law in pairs:
        assert fast.compiled and not ref_law.compiled
    for _ in range(8):
        ref, fb = _random_cycle(robot, rng)
        for fast, ref_law in pairs:
            a, b = fast.update(ref, fb), ref_law.update(ref, fb)
            assert a.kind is b.kind
            _close(a.torque, b.torque)
            _close(a.velocity_offset, b.velocity_offset)
            _close(a.position, b.position)
            # the torque laws see the state extrapolated over the command lead
            _close(fast.update_ahead(ref, fb, lead).torque,
                   ref_law.update(ref, predict_state(fb, lead, ref.qdd)).torque)


def test_law_torque_dispatches_like_the_laws():
    robot = load_robot("puma560")
    rng = np.random.default_rng(5)
    ref, fb = _random_cycle(robot, rng)
    ws, sc = K.workspace(robot.dof)
    for law in _laws(robot, robot.gains, True):
        _, cfg, body, coef, *_ = law.kernel
        tau = np.empty(robot.dof)
        K.law_torque(cfg, body, coef, 2e-3, ref.q, ref.qd, ref.qdd, fb.q, fb.qd, ws, sc, tau)
        _close(tau, law.update_ahead(ref, fb, 2e-3).torque)


def test_models_without_a_serial_chain_keep_the_pinocchio_path():
    fivebar = load_robot("fivebar")
    for name in ("feedforward", "pd-gravity", "computed-torque"):
        assert not make_law(name, fivebar).compiled
        with pytest.raises(ServoError, match="no compiled servo law"):
            make_law(name, fivebar, compiled=True)
    assert not make_law("pd-gravity", load_robot("puma560"), compiled=False).compiled


def test_a_decentralized_law_neither_imports_nor_compiles_the_kernels():
    code = ("import sys\n"
            "from vrc.controller.model import load_robot\n"
            "from vrc.controller.servo import make_law\n"
            "make_law('decentralized', load_robot('puma560'))\n"
            "assert 'vrc.controller.servo.law_kernels' not in sys.modules\n"
            "assert 'numba' not in sys.modules\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
