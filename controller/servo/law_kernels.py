"""The joint-space servo laws in compiled code (numba): rigid-body dynamics of a serial chain and
the torque of the feed-forward, PD + gravity and computed-torque laws, one call per bus cycle.

Same arithmetic as the Python laws over Pinocchio (:mod:`vrc.controller.servo.laws`,
:mod:`vrc.controller.model.robot`), in the same order of operations where it matters (no
``fastmath``, so no fused multiply-add): the tests find them equal to 1e-10. The chain is the
description the robot model gives the drives' compiled plant (:meth:`Robot.serial_chain`,
:class:`vrc.drives.chain.SerialChain`: revolute-Z joints, each placed in its parent by ``rot``,
``pos``, spatial inertia (linear, angular) order), packed here into three arrays so that a call
passes few arguments (:func:`pack`). Every kernel works in caller-provided workspaces
(:func:`workspace`) and allocates nothing.

Array layouts (float64, C order; ``n`` joints):

* ``cfg`` (N_CFG,): ``CFG_GX..GZ`` gravity [m/s²] in the base frame, ``CFG_INV_EPS`` 1/ε of the
  Coulomb smoothing [s/rad], ``CFG_LAW`` (``LAW_*``), ``CFG_FRICTION`` (``FRICTION_*``, the
  order of :class:`~vrc.controller.servo.laws.FrictionCompensation`), ``CFG_GRAVITY`` (1.0: the
  PD law adds g(q); 0.0: plain PD);
* ``body`` (n, BODY_W): per joint ``B_ROT`` (9, row-major ``rot``), ``B_POS`` (3) [m],
  ``B_INERTIA`` (36, row-major spatial inertia) [kg, kg·m, kg·m²];
* ``coef`` (N_COEF, n): rows ``C_KP``, ``C_KD`` (the law's gains, joint side: N·m/rad and
  N·m·s/rad for PD, 1/s² and 1/s for computed torque), ``C_RATE`` (Λ = K_P/K_D) [1/s],
  ``C_ARM`` armature k_r² I_m [kg·m²], ``C_VISC`` [N·m·s/rad], ``C_CMEAN``, ``C_CHALF`` [N·m];
* workspaces ``ws`` (n, WS_W) and ``sc`` (N_SC, n), contents undefined between calls.

The small helpers are inlined into their callers (``inline="always"``): fewer functions to
compile on a fresh install (a cold compile of one law costs a few CPU seconds, mostly the RNEA).

This module is imported only when a torque or feed-forward law is built (a decentralized run
neither compiles nor loads it).
"""

from __future__ import annotations

import math

import numpy as np

# numba's njit, or without numba (or with VRC_NO_JIT=1) a no-op: the laws then use Pinocchio
from vrc.drives.kernel import AVAILABLE, njit  # noqa: F401  (AVAILABLE: read by laws.py)

# law codes (CFG_LAW); the decentralized law needs no kernel
LAW_FEEDFORWARD, LAW_PD_GRAVITY, LAW_COMPUTED_TORQUE = 1, 2, 3
# friction compensation codes (CFG_FRICTION), FrictionCompensation's order
FRICTION_NONE, FRICTION_DESIRED, FRICTION_MEASURED, FRICTION_REFERENCE = 0, 1, 2, 3

CFG_GX, CFG_GY, CFG_GZ, CFG_INV_EPS, CFG_LAW, CFG_FRICTION, CFG_GRAVITY = range(7)
N_CFG = 7
B_ROT, B_POS, B_INERTIA = 0, 9, 12
BODY_W = 48
C_KP, C_KD, C_RATE, C_ARM, C_VISC, C_CMEAN, C_CHALF = range(7)
N_COEF = 7
# workspace per body: R (9, child axes in the parent at q), v (6), a (6), f (6), composite
# inertia Ic (36)
_W_R, _W_V, _W_A, _W_F, _W_IC = 0, 9, 15, 21, 27
WS_W = 63
# scratch rows: predicted q, q̇; v (the computed-torque acceleration); friction velocity; zeros
SC_Q, SC_QD, SC_V, SC_VF, SC_ZERO, SC_DIAG = range(6)
N_SC = 6


# --------------------------------------------------------------------------- rigid-body dynamics

@njit(cache=True, nogil=True, inline="always")
def _rotations(q, body, ws):  # pragma: no cover - compiled
    """R_i = rot_i · Rz(q_i) into ws[i, _W_R:_W_R+9] (row-major)."""
    for i in range(q.shape[0]):
        cq = math.cos(q[i])
        sq = math.sin(q[i])
        for r in range(3):
            a0 = body[i, B_ROT + 3 * r]
            a1 = body[i, B_ROT + 3 * r + 1]
            ws[i, _W_R + 3 * r] = a0 * cq + a1 * sq
            ws[i, _W_R + 3 * r + 1] = -a0 * sq + a1 * cq
            ws[i, _W_R + 3 * r + 2] = body[i, B_ROT + 3 * r + 2]


@njit(cache=True, nogil=True)
def rnea_into(q, qd, qdd, body, gx, gy, gz, ws, tau):  # pragma: no cover - compiled
    """Rigid-body inverse dynamics B_rb(q) q̈ + C(q, q̇) q̇ + g(q) (n,) N·m into ``tau``: no rotor
    inertia, no friction (as :meth:`Robot.rnea`). ``q`` rad, ``qd`` rad/s, ``qdd`` rad/s² (n,);
    gravity (gx, gy, gz) m/s² in the base frame (the base accelerates by −g, as in Pinocchio).

    Motion vectors (linear, angular) in each joint's frame: v_i = X_i v_{i−1} + S q̇_i,
    a_i = X_i a_{i−1} + v_i × S q̇_i + S q̈_i, f_i = I_i a_i + v_i ×* I_i v_i; then backwards
    τ_i = Sᵀ f_i, f_{i−1} += X_iᵀ f_i, with X_i v = (Rᵀ(v_l + v_a × p), Rᵀ v_a)."""
    n = q.shape[0]
    _rotations(q, body, ws)
    # parent's velocity and acceleration (base: at rest, accelerating by −g)
    v0 = v1 = v2 = v3 = v4 = v5 = 0.0
    a0 = -gx
    a1 = -gy
    a2 = -gz
    a3 = a4 = a5 = 0.0
    for i in range(n):
        w = ws[i]
        px = body[i, B_POS]
        py = body[i, B_POS + 1]
        pz = body[i, B_POS + 2]
        lv0 = v0 + v4 * pz - v5 * py
        lv1 = v1 + v5 * px - v3 * pz
        lv2 = v2 + v3 * py - v4 * px
        la0 = a0 + a4 * pz - a5 * py
        la1 = a1 + a5 * px - a3 * pz
        la2 = a2 + a3 * py - a4 * px
        r00, r01, r02 = w[_W_R], w[_W_R + 1], w[_W_R + 2]
        r10, r11, r12 = w[_W_R + 3], w[_W_R + 4], w[_W_R + 5]
        r20, r21, r22 = w[_W_R + 6], w[_W_R + 7], w[_W_R + 8]
        # Rᵀ x: component r = R[0,r] x0 + R[1,r] x1 + R[2,r] x2
        nv0 = r00 * lv0 + r10 * lv1 + r20 * lv2
        nv1 = r01 * lv0 + r11 * lv1 + r21 * lv2
        nv2 = r02 * lv0 + r12 * lv1 + r22 * lv2
        nv3 = r00 * v3 + r10 * v4 + r20 * v5
        nv4 = r01 * v3 + r11 * v4 + r21 * v5
        nv5 = r02 * v3 + r12 * v4 + r22 * v5 + qd[i]
        wq = qd[i]
        # a = X a_p + v × S q̇ + S q̈ ; v × (0,0,0, 0,0,q̇) = (v_l1 q̇, −v_l0 q̇, 0, v_a1 q̇, −v_a0 q̇, 0)
        na0 = r00 * la0 + r10 * la1 + r20 * la2 + nv1 * wq
        na1 = r01 * la0 + r11 * la1 + r21 * la2 - nv0 * wq
        na2 = r02 * la0 + r12 * la1 + r22 * la2
        na3 = r00 * a3 + r10 * a4 + r20 * a5 + nv4 * wq
        na4 = r01 * a3 + r11 * a4 + r21 * a5 - nv3 * wq
        na5 = r02 * a3 + r12 * a4 + r22 * a5 + qdd[i]
        v0, v1, v2, v3, v4, v5 = nv0, nv1, nv2, nv3, nv4, nv5
        a0, a1, a2, a3, a4, a5 = na0, na1, na2, na3, na4, na5
        # f = I a + v ×* (I v); v ×* h = (v_a × h_l, v_a × h_a + v_l × h_l)
        h0 = h1 = h2 = h3 = h4 = h5 = 0.0
        for r in range(6):
            o = B_INERTIA + 6 * r
            ia = (body[i, o] * a0 + body[i, o + 1] * a1 + body[i, o + 2] * a2
                  + body[i, o + 3] * a3 + body[i, o + 4] * a4 + body[i, o + 5] * a5)
            iv = (body[i, o] * v0 + body[i, o + 1] * v1 + body[i, o + 2] * v2
                  + body[i, o + 3] * v3 + body[i, o + 4] * v4 + body[i, o + 5] * v5)
            w[_W_F + r] = ia
            if r == 0:
                h0 = iv
            elif r == 1:
                h1 = iv
            elif r == 2:
                h2 = iv
            elif r == 3:
                h3 = iv
            elif r == 4:
                h4 = iv
            else:
                h5 = iv
        w[_W_F] += v4 * h2 - v5 * h1
        w[_W_F + 1] += v5 * h0 - v3 * h2
        w[_W_F + 2] += v3 * h1 - v4 * h0
        w[_W_F + 3] += v4 * h5 - v5 * h4 + v1 * h2 - v2 * h1
        w[_W_F + 4] += v5 * h3 - v3 * h5 + v2 * h0 - v0 * h2
        w[_W_F + 5] += v3 * h4 - v4 * h3 + v0 * h1 - v1 * h0
    for i in range(n - 1, -1, -1):
        w = ws[i]
        tau[i] = w[_W_F + 5]
        if i == 0:
            break
        # parent: f_p += Xᵀ f = (R f_l, R f_a + p × R f_l)
        par = ws[i - 1]
        px = body[i, B_POS]
        py = body[i, B_POS + 1]
        pz = body[i, B_POS + 2]
        fl0 = w[_W_R] * w[_W_F] + w[_W_R + 1] * w[_W_F + 1] + w[_W_R + 2] * w[_W_F + 2]
        fl1 = w[_W_R + 3] * w[_W_F] + w[_W_R + 4] * w[_W_F + 1] + w[_W_R + 5] * w[_W_F + 2]
        fl2 = w[_W_R + 6] * w[_W_F] + w[_W_R + 7] * w[_W_F + 1] + w[_W_R + 8] * w[_W_F + 2]
        fa0 = w[_W_R] * w[_W_F + 3] + w[_W_R + 1] * w[_W_F + 4] + w[_W_R + 2] * w[_W_F + 5]
        fa1 = w[_W_R + 3] * w[_W_F + 3] + w[_W_R + 4] * w[_W_F + 4] + w[_W_R + 5] * w[_W_F + 5]
        fa2 = w[_W_R + 6] * w[_W_F + 3] + w[_W_R + 7] * w[_W_F + 4] + w[_W_R + 8] * w[_W_F + 5]
        par[_W_F] += fl0
        par[_W_F + 1] += fl1
        par[_W_F + 2] += fl2
        par[_W_F + 3] += fa0 + py * fl2 - pz * fl1
        par[_W_F + 4] += fa1 + pz * fl0 - px * fl2
        par[_W_F + 5] += fa2 + px * fl1 - py * fl0


@njit(cache=True, nogil=True, inline="always")
def gravity_into(q, body, gx, gy, gz, ws, zeros, tau):  # pragma: no cover - compiled
    """Gravity torque g(q) (n,) N·m into ``tau`` (as :meth:`Robot.gravity`); ``zeros`` (n,)
    must hold zeros (the RNEA at q̇ = q̈ = 0)."""
    rnea_into(q, zeros, zeros, body, gx, gy, gz, ws, tau)


@njit(cache=True, nogil=True, inline="always")
def _transform_matrix(w, px, py, pz, X):  # pragma: no cover - compiled
    """X (6, 6): the motion transform parent → child [[Rᵀ, −Rᵀ[p]×], [0, Rᵀ]] of ws row ``w``."""
    for r in range(6):
        for k in range(6):
            X[r, k] = 0.0
    for r in range(3):
        for k in range(3):
            rt = w[_W_R + 3 * k + r]  # Rᵀ[r, k]
            X[r, k] = rt
            X[3 + r, 3 + k] = rt
    # −Rᵀ[p]×: column k of [p]× is p × e_k... ([p]×)[m, k] = ε: rows (0, −pz, py), (pz, 0, −px),
    # (−py, px, 0)
    for r in range(3):
        t0 = w[_W_R + r]
        t1 = w[_W_R + 3 + r]
        t2 = w[_W_R + 6 + r]  # Rᵀ[r, 0..2]
        X[r, 3] = -(t1 * pz - t2 * py)
        X[r, 4] = -(-t0 * pz + t2 * px)
        X[r, 5] = -(t0 * py - t1 * px)


@njit(cache=True, nogil=True)
def _composite_inertias(q, body, ws):  # pragma: no cover - compiled
    """Composite inertias Ic_i = I_i + X_{i+1}ᵀ Ic_{i+1} X_{i+1} (each in joint i's frame) into
    ws[i, _W_IC:], and the rotations R_i."""
    n = q.shape[0]
    _rotations(q, body, ws)
    for i in range(n):
        for k in range(36):
            ws[i, _W_IC + k] = body[i, B_INERTIA + k]
    X = np.empty((6, 6))
    T = np.empty((6, 6))
    for i in range(n - 1, 0, -1):
        w = ws[i]
        _transform_matrix(w, body[i, B_POS], body[i, B_POS + 1], body[i, B_POS + 2], X)
        for r in range(6):  # T = Ic X
            for k in range(6):
                acc = 0.0
                for m in range(6):
                    acc += w[_W_IC + 6 * r + m] * X[m, k]
                T[r, k] = acc
        par = ws[i - 1]
        for r in range(6):  # Ic_p += Xᵀ T
            for k in range(6):
                acc = 0.0
                for m in range(6):
                    acc += X[m, r] * T[m, k]
                par[_W_IC + 6 * r + k] += acc


@njit(cache=True, nogil=True)
def mass_diag_into(q, body, armature, ws, out):  # pragma: no cover - compiled
    """diag B(q) (n,) kg·m² into ``out``: Sᵀ Ic_i S + armature_i (rotor inertia included, as the
    diagonal of :meth:`Robot.mass_matrix`)."""
    _composite_inertias(q, body, ws)
    for i in range(q.shape[0]):
        out[i] = ws[i, _W_IC + 35] + armature[i]


@njit(cache=True, nogil=True)
def mass_matrix_into(q, body, armature, ws, M):  # pragma: no cover - compiled
    """B(q) (n, n) kg·m² into ``M`` (CRBA; symmetric, armature on the diagonal, as
    :meth:`Robot.mass_matrix`): M_ii = Sᵀ Ic_i S, M_ji = Sᵀ X_{j+1}ᵀ… X_iᵀ Ic_i S for j < i."""
    n = q.shape[0]
    _composite_inertias(q, body, ws)
    f = np.empty(6)
    g = np.empty(6)
    for i in range(n):
        w = ws[i]
        for r in range(6):
            f[r] = w[_W_IC + 6 * r + 5]
        M[i, i] = f[5] + armature[i]
        for j in range(i, 0, -1):  # f ← X_jᵀ f (frame j → j − 1)
            wj = ws[j]
            px = body[j, B_POS]
            py = body[j, B_POS + 1]
            pz = body[j, B_POS + 2]
            for r in range(3):
                g[r] = wj[_W_R + 3 * r] * f[0] + wj[_W_R + 3 * r + 1] * f[1] \
                    + wj[_W_R + 3 * r + 2] * f[2]
                g[3 + r] = wj[_W_R + 3 * r] * f[3] + wj[_W_R + 3 * r + 1] * f[4] \
                    + wj[_W_R + 3 * r + 2] * f[5]
            f[0] = g[0]
            f[1] = g[1]
            f[2] = g[2]
            f[3] = g[3] + py * g[2] - pz * g[1]
            f[4] = g[4] + pz * g[0] - px * g[2]
            f[5] = g[5] + px * g[1] - py * g[0]
            M[j - 1, i] = f[5]
            M[i, j - 1] = f[5]


@njit(cache=True, nogil=True, inline="always")
def friction_add(v, coef, inv_eps, tau):  # pragma: no cover - compiled
    """tau += the model's joint friction at velocity ``v`` (n,) rad/s (as :meth:`Robot.friction`):
    viscous·v + (mean + half·t)·t, t = tanh(v/ε)."""
    for i in range(v.shape[0]):
        t = math.tanh(v[i] * inv_eps)
        tau[i] = tau[i] + (coef[C_VISC, i] * v[i] + (coef[C_CMEAN, i] + coef[C_CHALF, i] * t) * t)


@njit(cache=True, nogil=True, inline="always")
def predict_into(q, qd, qdd, lead, q_out, qd_out):  # pragma: no cover - compiled
    """The state ``lead`` s ahead under constant acceleration ``qdd`` (n,) rad/s² (as
    :func:`vrc.controller.servo.delay.predict_state`): q + q̇ L + ½ q̈ L², q̇ + q̈ L."""
    half = 0.5 * lead * lead
    for i in range(q.shape[0]):
        q_out[i] = q[i] + lead * qd[i] + half * qdd[i]
        qd_out[i] = qd[i] + lead * qdd[i]


# --------------------------------------------------------------------------------------- laws

@njit(cache=True, nogil=True, inline="always")
def _friction_velocity(mode, r_q, r_qd, q, qd, coef, out):  # pragma: no cover - compiled
    """The velocity friction is compensated at (laws._friction_velocity); False for NONE."""
    n = q.shape[0]
    if mode == FRICTION_REFERENCE:
        for i in range(n):
            out[i] = r_qd[i] + coef[C_RATE, i] * (r_q[i] - q[i])
    elif mode == FRICTION_DESIRED:
        for i in range(n):
            out[i] = r_qd[i]
    elif mode == FRICTION_MEASURED:
        for i in range(n):
            out[i] = qd[i]
    else:
        return False
    return True


@njit(cache=True, nogil=True)
def feedforward_torque(cfg, body, coef, lead, r_q, r_qd, r_qdd, f_q, f_qd, ws, sc,
                       tau):  # pragma: no cover - compiled
    """FeedforwardLaw's torque offset g(q_d) + diag(B(q_d)) q̈_d (n,) N·m into ``tau`` (its
    velocity offset is q̇_d itself): from the reference only (``lead``, ``r_qd``, ``f_q``,
    ``f_qd`` unused; the arguments of the torque laws, so that a caller treats all alike)."""
    n = r_q.shape[0]
    for i in range(n):
        sc[SC_ZERO, i] = 0.0
    mass_diag_into(r_q, body, coef[C_ARM], ws, sc[SC_DIAG])
    gravity_into(r_q, body, cfg[CFG_GX], cfg[CFG_GY], cfg[CFG_GZ], ws, sc[SC_ZERO], tau)
    for i in range(n):
        tau[i] = tau[i] + sc[SC_DIAG, i] * r_qdd[i]


@njit(cache=True, nogil=True)
def pd_gravity_torque(cfg, body, coef, lead, r_q, r_qd, r_qdd, f_q, f_qd, ws, sc,
                      tau):  # pragma: no cover - compiled
    """PdGravityLaw: τ = K_P e + K_D ė (+ g(q)) (+ friction(v_f)) (n,) N·m into ``tau``, at the
    measured state (``f_q`` rad, ``f_qd`` rad/s) extrapolated ``lead`` s with q̈_d
    (predict_state; lead 0: as measured)."""
    n = r_q.shape[0]
    q = sc[SC_Q]
    qd = sc[SC_QD]
    predict_into(f_q, f_qd, r_qdd, lead, q, qd)
    for i in range(n):
        tau[i] = coef[C_KP, i] * (r_q[i] - q[i]) + coef[C_KD, i] * (r_qd[i] - qd[i])
    if cfg[CFG_GRAVITY] != 0.0:
        g = sc[SC_V]
        for i in range(n):
            sc[SC_ZERO, i] = 0.0
        gravity_into(q, body, cfg[CFG_GX], cfg[CFG_GY], cfg[CFG_GZ], ws, sc[SC_ZERO], g)
        for i in range(n):
            tau[i] = tau[i] + g[i]
    vf = sc[SC_VF]
    if _friction_velocity(int(cfg[CFG_FRICTION]), r_q, r_qd, q, qd, coef, vf):
        friction_add(vf, coef, cfg[CFG_INV_EPS], tau)


@njit(cache=True, nogil=True)
def computed_torque(cfg, body, coef, lead, r_q, r_qd, r_qdd, f_q, f_qd, ws, sc,
                    tau):  # pragma: no cover - compiled
    """ComputedTorqueLaw (its rigid-body path): v = q̈_d + K_D ė + K_P e,
    τ = RNEA(q, q̇, v) + armature·v (+ friction(v_f)) (n,) N·m into ``tau``, at the measured
    state extrapolated ``lead`` s with q̈_d (predict_state; lead 0: as measured)."""
    n = r_q.shape[0]
    q = sc[SC_Q]
    qd = sc[SC_QD]
    v = sc[SC_V]
    predict_into(f_q, f_qd, r_qdd, lead, q, qd)
    for i in range(n):
        v[i] = r_qdd[i] + coef[C_KD, i] * (r_qd[i] - qd[i]) + coef[C_KP, i] * (r_q[i] - q[i])
    rnea_into(q, qd, v, body, cfg[CFG_GX], cfg[CFG_GY], cfg[CFG_GZ], ws, tau)
    for i in range(n):
        tau[i] = tau[i] + coef[C_ARM, i] * v[i]
    vf = sc[SC_VF]
    if _friction_velocity(int(cfg[CFG_FRICTION]), r_q, r_qd, q, qd, coef, vf):
        friction_add(vf, coef, cfg[CFG_INV_EPS], tau)


@njit(cache=True, nogil=True)
def law_torque(cfg, body, coef, lead, r_q, r_qd, r_qdd, f_q, f_qd, ws, sc,
               tau):  # pragma: no cover - compiled
    """The torque (n,) N·m of the law ``cfg[CFG_LAW]`` into ``tau``: the entry point of a
    compiled bus-cycle loop. Reference ``r_q`` rad, ``r_qd`` rad/s, ``r_qdd`` rad/s² at
    t + lead; feedback ``f_q``, ``f_qd`` measured at t (the torque laws extrapolate it by
    ``lead`` s, as ServoSim.command_for does; the feed-forward law ignores it). The three law
    kernels below take the same arguments: a caller that knows its law calls one of them
    directly (this dispatch compiles all three)."""
    code = int(cfg[CFG_LAW])
    if code == LAW_COMPUTED_TORQUE:
        computed_torque(cfg, body, coef, lead, r_q, r_qd, r_qdd, f_q, f_qd, ws, sc, tau)
    elif code == LAW_PD_GRAVITY:
        pd_gravity_torque(cfg, body, coef, lead, r_q, r_qd, r_qdd, f_q, f_qd, ws, sc, tau)
    else:
        feedforward_torque(cfg, body, coef, lead, r_q, r_qd, r_qdd, f_q, f_qd, ws, sc, tau)


# ------------------------------------------------------------------------------ packing (Python)

def pack_body(chain) -> np.ndarray:
    """``body`` (n, BODY_W) from a :class:`vrc.drives.chain.SerialChain`."""
    n = chain.n
    body = np.empty((n, BODY_W))
    body[:, B_ROT:B_ROT + 9] = np.asarray(chain.rot, float).reshape(n, 9)
    body[:, B_POS:B_POS + 3] = chain.pos
    body[:, B_INERTIA:B_INERTIA + 36] = np.asarray(chain.inertia, float).reshape(n, 36)
    return np.ascontiguousarray(body)


def pack(chain, law: int, kp=None, kd=None, rate=None, friction: int = FRICTION_NONE,
         gravity: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cfg, body, coef) of ``law`` (``LAW_*``) on ``chain`` (a SerialChain, the law's own
    model): gains ``kp``, ``kd``, ``rate`` (n,) (zeros when omitted), ``friction`` a
    ``FRICTION_*`` code, ``gravity`` the PD law's g(q) term."""
    n = chain.n
    cfg = np.zeros(N_CFG)
    cfg[CFG_GX:CFG_GZ + 1] = chain.gravity
    cfg[CFG_INV_EPS] = 1.0 / chain.smoothing
    cfg[CFG_LAW] = law
    cfg[CFG_FRICTION] = friction
    cfg[CFG_GRAVITY] = 1.0 if gravity else 0.0
    coef = np.zeros((N_COEF, n))
    for row, value in ((C_KP, kp), (C_KD, kd), (C_RATE, rate)):
        if value is not None:
            coef[row] = value
    coef[C_ARM] = chain.armature
    coef[C_VISC] = chain.viscous
    coef[C_CMEAN] = chain.coulomb_mean
    coef[C_CHALF] = chain.coulomb_half
    return cfg, pack_body(chain), coef


def workspace(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Fresh workspaces (ws (n, WS_W), sc (N_SC, n)) for the kernels of an n-joint chain."""
    return np.zeros((n, WS_W)), np.zeros((N_SC, n))
