"""The servo hot path in compiled code (numba): the drives' inner loops of all axes and the plant's
integration, a whole bus period in one call.

Same arithmetic as the pure-Python reference (:meth:`vrc.drives.motor.ServoLoops.step`,
:meth:`vrc.drives.plant.Plant.run_free` over Pinocchio's ``aba``): encoder rounding half to even
like Python's ``round``, no fused multiply-add (numba's default, no ``fastmath``), the same order
of the integration (semi-implicit Euler). The articulated-body algorithm is written out for a
serial chain of revolute-Z joints (:class:`vrc.drives.chain.SerialChain`) and agrees with
Pinocchio's to rounding (tests check 1e-10).

Why compiled: in CPython one inner step (6 axes' cascades + ``pin.aba`` + integration) cost about
15 µs, i.e. 240 µs per 4 ms bus cycle at 4 kHz; compiled, a whole cycle is a few µs.

Array layouts (float64, C order; ``n`` axes):

* ``sp`` (N_SP, n): set-points and limits, rows ``SP_*`` (written by the drive nodes);
* ``prm`` (N_PRM, n): constant loop parameters, rows ``PRM_*``;
* ``st`` (N_ST, n): loop state, rows ``ST_*`` (flags stored as 0.0 / 1.0).

``cache=True``: the machine code is kept beside this file (or in numba's cache directory), so a
second process loads it instead of compiling. ``nogil=True``: a kernel call releases the GIL (it
touches no Python object), so another thread (a paced run's socket sender) runs meanwhile.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:  # numba is a dependency; without it (or with VRC_NO_JIT=1) the Python reference runs
    if os.environ.get("VRC_NO_JIT"):
        raise ImportError("VRC_NO_JIT set")
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only on installs without numba
    AVAILABLE = False

    def njit(*args, **kwargs):
        def wrap(f):
            return f

        return wrap if not args or not callable(args[0]) else args[0]


# per-axis loop code (drives.motor keeps the same values)
OFF, RUN_CSP, RUN_CSV, RUN_CST, STOP = 0, 1, 2, 3, 4

# set-point rows
(SP_P_PREV, SP_P_TARGET, SP_V_TARGET, SP_V_OFF, SP_T_TARGET, SP_T_OFF, SP_T_IP, SP_LIM_POS,
 SP_LIM_NEG, SP_FE_WINDOW, SP_FE_TIMEOUT, SP_CODE) = range(12)
N_SP = 12
SP_NAMES = ("p_prev", "p_target", "v_target", "v_off", "t_target", "t_off", "t_ip", "lim_pos",
            "lim_neg", "fe_window", "fe_timeout", "code")
# parameter rows
PRM_KC, PRM_GEAR, PRM_KPCM, PRM_VEL_KP, PRM_KPKI, PRM_DECEL_H, PRM_A_LAG = range(7)
N_PRM = 7
PRM_NAMES = ("kc", "gear", "kpcm", "vel_kp", "kpki", "decel_h", "a_lag")
# state rows
(ST_ENC, ST_P_DEM, ST_TAU_M, ST_TAU_CMD, ST_OUT, ST_SAT, ST_INTEG, ST_T_SINCE, ST_FE_TIMER,
 ST_FE_TRIPPED, ST_STOP_REF) = range(11)
N_ST = 11
ST_NAMES = ("enc", "p_dem", "tau_m", "tau_cmd", "out", "saturated", "integ", "t_since",
            "fe_timer", "fe_tripped", "stop_ref")


@njit(cache=True, nogil=True)
def drive_step(h, sp, prm, st, q, qd):  # pragma: no cover - compiled
    """One inner step h [s] of every axis for plant state ``q``, ``qd`` (n,) joint rad, rad/s;
    the joint torques land in ``st[ST_OUT]`` (N·m). Mirrors ``ServoLoops.step``."""
    n = q.shape[0]
    for i in range(n):
        code = int(sp[SP_CODE, i])
        enc = np.rint(q[i] * prm[PRM_KC, i])
        st[ST_ENC, i] = enc
        if code == OFF:
            st[ST_TAU_M, i] = 0.0
            st[ST_TAU_CMD, i] = 0.0
            st[ST_OUT, i] = 0.0
            st[ST_P_DEM, i] = enc
            st[ST_SAT, i] = 0.0
            continue
        e = 0.0
        if code == RUN_CST:
            st[ST_P_DEM, i] = enc
            tc = sp[SP_T_TARGET, i] + sp[SP_T_OFF, i]
        else:
            if code == RUN_CSP:
                ts = st[ST_T_SINCE, i]
                tip = sp[SP_T_IP, i]
                pp = sp[SP_P_PREV, i]
                frac = ts / tip if ts < tip else 1.0
                pd = pp + (sp[SP_P_TARGET, i] - pp) * frac
                st[ST_T_SINCE, i] = ts + h
                st[ST_P_DEM, i] = pd
                dev = pd - enc
                w_ref = prm[PRM_KPCM, i] * dev + sp[SP_V_OFF, i]
                if abs(dev) > sp[SP_FE_WINDOW, i]:
                    st[ST_FE_TIMER, i] += h
                    if st[ST_FE_TIMER, i] > sp[SP_FE_TIMEOUT, i]:
                        st[ST_FE_TRIPPED, i] = 1.0
                else:
                    st[ST_FE_TIMER, i] = 0.0
                off = sp[SP_T_OFF, i]
            elif code == RUN_CSV:
                st[ST_P_DEM, i] = enc
                w_ref = sp[SP_V_TARGET, i] + sp[SP_V_OFF, i]
                off = sp[SP_T_OFF, i]
            else:  # STOP: ramp the speed reference to zero, no feed-forward
                st[ST_P_DEM, i] = enc
                s = st[ST_STOP_REF, i]
                dh = prm[PRM_DECEL_H, i]
                if s > 0:
                    s = s - dh if s > dh else 0.0
                else:
                    s = s + dh if s < -dh else 0.0
                st[ST_STOP_REF, i] = s
                w_ref = s
                off = 0.0
            e = w_ref - qd[i] * prm[PRM_GEAR, i]
            tc = prm[PRM_VEL_KP, i] * e + prm[PRM_KPKI, i] * st[ST_INTEG, i] + off
        hi = sp[SP_LIM_POS, i]
        lo = -sp[SP_LIM_NEG, i]
        if tc > hi:
            tcs = hi
            sat = True
        elif tc < lo:
            tcs = lo
            sat = True
        else:
            tcs = tc
            sat = False
        # anti-windup: integrate unless saturated in the direction the error pushes
        if code != RUN_CST and (not sat or (tc > tcs) != (e > 0)):
            st[ST_INTEG, i] += e * h
        st[ST_SAT, i] = 1.0 if sat else 0.0
        st[ST_TAU_CMD, i] = tcs
        t = tcs + (st[ST_TAU_M, i] - tcs) * prm[PRM_A_LAG, i]
        st[ST_TAU_M, i] = t
        st[ST_OUT, i] = t * prm[PRM_GEAR, i]


@njit(cache=True, nogil=True)
def aba(q, qd, tau, rot, pos, inertia, armature, gravity):  # pragma: no cover - compiled
    """Joint accelerations (n,) of a revolute-Z serial chain under joint torques ``tau`` (n,)
    (friction already subtracted): Featherstone's articulated-body algorithm in Pinocchio's
    arrangement (gravity as a base acceleration −g, armature added to the joint's D)."""
    n = q.shape[0]
    ws = np.empty((n, WS_PER_BODY))
    qdd = np.empty(n)
    aba_into(q, qd, tau, rot, pos, inertia, armature, gravity, ws, qdd)
    return qdd


# workspace per body (floats): R 9, p 3, v 6, c 6, pA 6, IA 36, U 6, D⁻¹ 1, u 1
_W_R, _W_P, _W_V, _W_C, _W_PA, _W_IA, _W_U, _W_DINV, _W_UU = 0, 9, 12, 18, 24, 30, 66, 72, 73
WS_PER_BODY = 74


@njit(cache=True, nogil=True)
def _mul3(A, B, out):  # pragma: no cover - compiled
    """out = A·B (3×3)."""
    for r in range(3):
        for k in range(3):
            out[r, k] = A[r, 0] * B[0, k] + A[r, 1] * B[1, k] + A[r, 2] * B[2, k]


@njit(cache=True, nogil=True)
def aba_into(q, qd, tau, rot, pos, inertia, armature, gravity, ws, qdd):  # pragma: no cover
    """:func:`aba` writing q̈ into ``qdd`` (n,), with the caller's workspace ``ws``
    (n, WS_PER_BODY): no allocation per call. The spatial transforms X_i (parent → child) are
    used in their block form [[Rᵀ, −Rᵀ[p]×], [0, Rᵀ]] (R, p: the child's axes and origin in
    the parent), so Xᵀ I X costs a few 3×3 products instead of two dense 6×6 ones."""
    n = q.shape[0]
    M = np.empty((3, 3))
    T = np.empty((3, 3))
    A2 = np.empty((3, 3))
    B2 = np.empty((3, 3))
    C2 = np.empty((3, 3))
    Rt = np.empty((3, 3))
    f = np.empty(6)
    a = np.empty(6)
    vp = np.zeros(6)
    for i in range(n):
        w = ws[i]
        cq = math.cos(q[i])
        sq = math.sin(q[i])
        # R = rot_i · Rz(q_i): child axes in the parent; p = pos_i
        for r in range(3):
            a0 = rot[i, r, 0]
            a1 = rot[i, r, 1]
            w[_W_R + 3 * r] = a0 * cq + a1 * sq
            w[_W_R + 3 * r + 1] = -a0 * sq + a1 * cq
            w[_W_R + 3 * r + 2] = rot[i, r, 2]
        px = pos[i, 0]
        py = pos[i, 1]
        pz = pos[i, 2]
        w[_W_P] = px
        w[_W_P + 1] = py
        w[_W_P + 2] = pz
        # v_i = X_i v_{i-1} + S q̇_i: linear Rᵀ(v_l − p × v_a) ... written as Rᵀ(v_l + v_a × p)
        if i > 0:
            for k in range(6):
                vp[k] = ws[i - 1, _W_V + k]
        ll0 = vp[0] + vp[4] * pz - vp[5] * py
        ll1 = vp[1] + vp[5] * px - vp[3] * pz
        ll2 = vp[2] + vp[3] * py - vp[4] * px
        for r in range(3):
            w[_W_V + r] = (w[_W_R + r] * ll0 + w[_W_R + 3 + r] * ll1
                           + w[_W_R + 6 + r] * ll2)
            w[_W_V + 3 + r] = (w[_W_R + r] * vp[3] + w[_W_R + 3 + r] * vp[4]
                               + w[_W_R + 6 + r] * vp[5])
        w[_W_V + 5] += qd[i]
        # bias acceleration c = v × (S q̇), S q̇ = (0,0,0, 0,0,q̇)
        wq = qd[i]
        w[_W_C] = w[_W_V + 1] * wq
        w[_W_C + 1] = -w[_W_V] * wq
        w[_W_C + 2] = 0.0
        w[_W_C + 3] = w[_W_V + 4] * wq
        w[_W_C + 4] = -w[_W_V + 3] * wq
        w[_W_C + 5] = 0.0
        # pA = v ×* (I v); IA = I
        for r in range(6):
            acc = 0.0
            for k in range(6):
                ik = inertia[i, r, k]
                w[_W_IA + 6 * r + k] = ik
                acc += ik * w[_W_V + k]
            f[r] = acc
        vl0, vl1, vl2 = w[_W_V], w[_W_V + 1], w[_W_V + 2]
        va0, va1, va2 = w[_W_V + 3], w[_W_V + 4], w[_W_V + 5]
        w[_W_PA] = va1 * f[2] - va2 * f[1]
        w[_W_PA + 1] = va2 * f[0] - va0 * f[2]
        w[_W_PA + 2] = va0 * f[1] - va1 * f[0]
        w[_W_PA + 3] = va1 * f[5] - va2 * f[4] + vl1 * f[2] - vl2 * f[1]
        w[_W_PA + 4] = va2 * f[3] - va0 * f[5] + vl2 * f[0] - vl0 * f[2]
        w[_W_PA + 5] = va0 * f[4] - va1 * f[3] + vl0 * f[1] - vl1 * f[0]
    for i in range(n - 1, -1, -1):
        w = ws[i]
        for r in range(6):
            w[_W_U + r] = w[_W_IA + 6 * r + 5]
        dinv = 1.0 / (w[_W_U + 5] + armature[i])
        w[_W_DINV] = dinv
        ui = tau[i] - w[_W_PA + 5]
        w[_W_UU] = ui
        if i == 0:
            break
        # Ia_a = IA − U Uᵀ / D ; f = pA + Ia_a c + U u / D
        for r in range(6):
            ur = w[_W_U + r] * dinv
            for k in range(6):
                w[_W_IA + 6 * r + k] -= ur * w[_W_U + k]
        ud = ui * dinv
        for r in range(6):
            acc = w[_W_PA + r] + w[_W_U + r] * ud
            for k in range(6):
                acc += w[_W_IA + 6 * r + k] * w[_W_C + k]
            f[r] = acc
        # parent: IA_p += Xᵀ Ia_a X, pA_p += Xᵀ f, with Xᵀ = [[R, 0], [[p]× R, R]].
        # Ia_a = [[A, B], [Bᵀ, C]] → A' = R A Rᵀ, B' = R B Rᵀ, C' = R C Rᵀ and
        # Xᵀ Ia_a X = [[A', B' − A'[p]×], [[p]× A' + B'ᵀ, C' + [p]× B' − B'ᵀ[p]× − [p]× A'[p]×]]
        for r in range(3):
            for k in range(3):
                Rt[r, k] = w[_W_R + 3 * k + r]
        for blk in range(3):
            ro = 0 if blk < 2 else 3
            co = 0 if blk == 0 else 3
            for r in range(3):
                for k in range(3):
                    M[r, k] = w[_W_IA + 6 * (ro + r) + co + k]
            for r in range(3):  # T = R M
                for k in range(3):
                    T[r, k] = (w[_W_R + 3 * r] * M[0, k] + w[_W_R + 3 * r + 1] * M[1, k]
                               + w[_W_R + 3 * r + 2] * M[2, k])
            if blk == 0:
                _mul3(T, Rt, A2)
            elif blk == 1:
                _mul3(T, Rt, B2)
            else:
                _mul3(T, Rt, C2)
        px = w[_W_P]
        py = w[_W_P + 1]
        pz = w[_W_P + 2]
        # A'[p]× (column k of [p]×: e_k × ... ) : (X[p]×)[r,:] = (X[r,1]pz − X[r,2]py,
        # X[r,2]px − X[r,0]pz, X[r,0]py − X[r,1]px)
        par = ws[i - 1]
        for r in range(3):
            ap0 = A2[r, 1] * pz - A2[r, 2] * py
            ap1 = A2[r, 2] * px - A2[r, 0] * pz
            ap2 = A2[r, 0] * py - A2[r, 1] * px
            T[r, 0] = ap0
            T[r, 1] = ap1
            T[r, 2] = ap2
            # top-left, top-right
            for k in range(3):
                par[_W_IA + 6 * r + k] += A2[r, k]
            par[_W_IA + 6 * r + 3] += B2[r, 0] - ap0
            par[_W_IA + 6 * r + 4] += B2[r, 1] - ap1
            par[_W_IA + 6 * r + 5] += B2[r, 2] - ap2
        # M = [p]× A' + B'ᵀ (bottom-left); ([p]× Y)[r,k]: rows (py Y2k − pz Y1k, pz Y0k −
        # px Y2k, px Y1k − py Y0k)
        for k in range(3):
            M[0, k] = py * A2[2, k] - pz * A2[1, k] + B2[k, 0]
            M[1, k] = pz * A2[0, k] - px * A2[2, k] + B2[k, 1]
            M[2, k] = px * A2[1, k] - py * A2[0, k] + B2[k, 2]
        for r in range(3):
            for k in range(3):
                par[_W_IA + 6 * (3 + r) + k] += M[r, k]
        # bottom-right: C' + [p]× B' − B'ᵀ[p]× − [p]× (A'[p]×)  (T holds A'[p]×)
        for k in range(3):
            pb0 = py * B2[2, k] - pz * B2[1, k]
            pb1 = pz * B2[0, k] - px * B2[2, k]
            pb2 = px * B2[1, k] - py * B2[0, k]
            pt0 = py * T[2, k] - pz * T[1, k]
            pt1 = pz * T[0, k] - px * T[2, k]
            pt2 = px * T[1, k] - py * T[0, k]
            M[0, k] = pb0 - pt0
            M[1, k] = pb1 - pt1
            M[2, k] = pb2 - pt2
        for r in range(3):
            bp0 = B2[1, r] * pz - B2[2, r] * py  # (B'ᵀ[p]×)[r, :] from column r of B'
            bp1 = B2[2, r] * px - B2[0, r] * pz
            bp2 = B2[0, r] * py - B2[1, r] * px
            par[_W_IA + 6 * (3 + r) + 3] += C2[r, 0] + M[r, 0] - bp0
            par[_W_IA + 6 * (3 + r) + 4] += C2[r, 1] + M[r, 1] - bp1
            par[_W_IA + 6 * (3 + r) + 5] += C2[r, 2] + M[r, 2] - bp2
        # pA_p += Xᵀ f = (R f_l, [p]× R f_l + R f_a)
        for r in range(3):
            a[r] = (w[_W_R + 3 * r] * f[0] + w[_W_R + 3 * r + 1] * f[1]
                    + w[_W_R + 3 * r + 2] * f[2])
            a[3 + r] = (w[_W_R + 3 * r] * f[3] + w[_W_R + 3 * r + 1] * f[4]
                        + w[_W_R + 3 * r + 2] * f[5])
        par[_W_PA] += a[0]
        par[_W_PA + 1] += a[1]
        par[_W_PA + 2] += a[2]
        par[_W_PA + 3] += py * a[2] - pz * a[1] + a[3]
        par[_W_PA + 4] += pz * a[0] - px * a[2] + a[4]
        par[_W_PA + 5] += px * a[1] - py * a[0] + a[5]
    # forward pass: a_i = X_i a_{i−1} + c_i, q̈_i = D⁻¹(u − Uᵀ a_i), a_i += S q̈_i
    vp[0] = -gravity[0]
    vp[1] = -gravity[1]
    vp[2] = -gravity[2]
    vp[3] = 0.0
    vp[4] = 0.0
    vp[5] = 0.0
    for i in range(n):
        w = ws[i]
        px = w[_W_P]
        py = w[_W_P + 1]
        pz = w[_W_P + 2]
        ll0 = vp[0] + vp[4] * pz - vp[5] * py
        ll1 = vp[1] + vp[5] * px - vp[3] * pz
        ll2 = vp[2] + vp[3] * py - vp[4] * px
        for r in range(3):
            a[r] = (w[_W_R + r] * ll0 + w[_W_R + 3 + r] * ll1 + w[_W_R + 6 + r] * ll2
                    + w[_W_C + r])
            a[3 + r] = (w[_W_R + r] * vp[3] + w[_W_R + 3 + r] * vp[4]
                        + w[_W_R + 6 + r] * vp[5] + w[_W_C + 3 + r])
        ua = 0.0
        for r in range(6):
            ua += w[_W_U + r] * a[r]
        qi = w[_W_DINV] * w[_W_UU] - w[_W_DINV] * ua
        qdd[i] = qi
        a[5] += qi
        for r in range(6):
            vp[r] = a[r]


@njit(cache=True, nogil=True)
def friction(qd, viscous, coulomb_mean, coulomb_half, inv_smoothing):  # pragma: no cover
    """Joint friction (n,) N·m: viscous·q̇ + (mean + half·t)·t, t = tanh(q̇/ε)."""
    n = qd.shape[0]
    out = np.empty(n)
    for i in range(n):
        t = math.tanh(qd[i] * inv_smoothing)
        out[i] = viscous[i] * qd[i] + (coulomb_mean[i] + coulomb_half[i] * t) * t
    return out


@njit(cache=True, nogil=True)
def run_held(steps, h, sp, prm, st, q, qd, qdd):  # pragma: no cover - compiled
    """``steps`` inner steps with every brake closed: the drive loops run against joints that do
    not move (``q`` fixed; ``qd``, ``qdd`` zero from the first step on, as
    :meth:`vrc.drives.plant.Plant.step` holds them). ``qd``, ``qdd`` (n,) updated in place.
    Returns the last joint torques (n,) N·m."""
    n = q.shape[0]
    for _ in range(steps):
        drive_step(h, sp, prm, st, q, qd)
        for i in range(n):
            qd[i] = 0.0
            qdd[i] = 0.0
    return st[ST_OUT].copy()


_warm = False


def warm_up() -> None:
    """Compile (or load from the cache) every kernel now, on a one-joint dummy, so that the first
    bus cycle does not pay for it (a threaded bus would miss its deadline)."""
    global _warm
    if _warm or not AVAILABLE:
        return
    one = np.ones(1)
    sp = np.zeros((N_SP, 1))
    st = np.zeros((N_ST, 1))
    prm = np.ones((N_PRM, 1))
    eye = np.eye(6).reshape(1, 6, 6)
    rot = np.eye(3).reshape(1, 3, 3)
    # (``aba`` itself, a wrapper the tests call, is left to compile on first use)
    drive_step(1e-3, sp, prm, st, one * 0.0, one * 0.0)
    run_period(1, 1e-3, sp, prm, st, one * 0.0, one * 0.0, one * 0.0, one * 0.0, rot,
               np.zeros((1, 3)), eye, one, np.zeros(3), one, one, one, 1.0)
    run_held(1, 1e-3, sp, prm, st, one * 0.0, one * 0.0, one * 0.0)
    _warm = True


# ---------------------------------------------------------------------- whole bus cycles
# Per-cycle RPDO rows of :func:`run_cycles` (``rx`` (k, N_RX, n)): the values the SYNC of that
# cycle latches, in bus units (increments, ‰, increments/s).
RX_TARGET, RX_TQ_OFF, RX_V_OFF, RX_T_TARGET = range(4)
N_RX = 4
# Per-axis rows of ``ax`` (N_AX, n): constants of the SYNC work and the nodes' stored values
# (updated in place: what the last latched RPDO left in 0x607A / 0x60B2 / 0x60B1 / 0x6071).
(AX_OFFSET, AX_LO, AX_HI, AX_RATED, AX_CM, AX_PERMILLE, AX_TW, AX_SW_BASE, AX_MODE, AX_POS_LO,
 AX_POS_HI, AX_TARGET, AX_TQ_OFF, AX_V_OFF, AX_T_TARGET, AX_CLAMPED) = range(16)
N_AX = 16
# Flags of ``cfg``: which RPDO objects are mapped, whether software limits are watched, and
# PLAIN: one period of drives and plant only (no SYNC work, no supervision check, no frames);
# TRIPPED (set by the kernel): the last cycle run ended where the drives' supervision acts
CFG_TQ_OFF, CFG_V_OFF, CFG_T_TARGET, CFG_LIMITS, CFG_PLAIN, CFG_TRIPPED = range(6)
N_CFG = 6
# Per-cycle TPDO values of ``tx`` (k, N_TX, n): statusword, position actual [increments],
# velocity actual [increments/s], torque actual [‰]; and the joint torque after the period.
TX_SW, TX_POS, TX_VEL, TX_TQ, TX_TAU = range(5)
N_TX = 5
# The hub's accounting state ``hub`` (N_HUB,), as drives.bus.LockstepChannel keeps it
(HUB_CURSOR, HUB_START, HUB_FRAMES, HUB_BITS, HUB_BUSY, HUB_TOTAL, HUB_MAX_LOAD, HUB_STAMP,
 HUB_S_FRAMES, HUB_S_BITS, HUB_S_BUSY, HUB_S_PERIOD, HUB_CLOSED) = range(13)
N_HUB = 13
# statusword bits the SYNC work sets (CiA 402, as drives.node)
_SWB_FOLLOWS, _SWB_FE, _SWB_TR, _SWB_IL = 1 << 12, 1 << 13, 1 << 10, 1 << 11


@njit(cache=True, nogil=True)
def _copy2(dst, src):  # pragma: no cover - compiled
    """dst[:, :] = src (an explicit loop: numba's slice assignment costs seconds to compile)."""
    for r in range(src.shape[0]):
        for c in range(src.shape[1]):
            dst[r, c] = src[r, c]


@njit(cache=True, nogil=True)
def _copy1(dst, src):  # pragma: no cover - compiled
    """dst[:] = src."""
    for r in range(src.shape[0]):
        dst[r] = src[r]


# The parts of one cycle (inlined where they are called: the block kernels compile each as
# part of their own body, not as separate functions the caller would link and re-optimize).


@njit(inline="always")
def cycle_latch(j, rx, ax, cfg, sp, st):  # pragma: no cover - compiled
    """SYNC ``j``: latch the RPDO values ``rx[j]`` (CSP: a new interpolation interval towards
    the clamped target, as DriveNode.new_position_target; offsets and target torque when
    changed, as DriveSystem._apply_rpdo)."""
    n = sp.shape[1]
    has_tq, has_v, has_t = cfg[CFG_TQ_OFF] != 0.0, cfg[CFG_V_OFF] != 0.0, cfg[CFG_T_TARGET] != 0.0
    for i in range(n):
        if ax[AX_MODE, i] == 8.0:
            raw = rx[j, RX_TARGET, i]
            ax[AX_TARGET, i] = raw
            target = raw + ax[AX_OFFSET, i]
            lo = ax[AX_LO, i]
            hi = ax[AX_HI, i]
            ax[AX_CLAMPED, i] = 0.0
            if lo < hi and not (lo <= target <= hi):
                target = min(max(target, lo), hi)
                ax[AX_CLAMPED, i] = 1.0
            sp[SP_P_PREV, i] = st[ST_P_DEM, i]
            st[ST_T_SINCE, i] = 0.0
            sp[SP_P_TARGET, i] = target
        if has_tq:
            v = rx[j, RX_TQ_OFF, i]
            if v != ax[AX_TQ_OFF, i]:
                ax[AX_TQ_OFF, i] = v
                sp[SP_T_OFF, i] = v * ax[AX_RATED, i] / 1000.0
        if has_v:
            v = rx[j, RX_V_OFF, i]
            if v != ax[AX_V_OFF, i]:
                ax[AX_V_OFF, i] = v
                sp[SP_V_OFF, i] = v * ax[AX_CM, i]
        if has_t:
            v = rx[j, RX_T_TARGET, i]
            if v != ax[AX_T_TARGET, i]:
                ax[AX_T_TARGET, i] = v
                sp[SP_T_TARGET, i] = v * ax[AX_RATED, i] / 1000.0


@njit(inline="always")
def cycle_tpdo(j, ax, sp, prm, st, qd, tx):  # pragma: no cover - compiled
    """The TPDO values of SYNC ``j`` into ``tx[j]`` (as DriveSystem._columns)."""
    n = sp.shape[1]
    for i in range(n):
        enc = st[ST_ENC, i]
        bits = int(ax[AX_SW_BASE, i])
        m = ax[AX_MODE, i]
        if m == 8.0:
            bits |= _SWB_FOLLOWS
            fe = abs(st[ST_P_DEM, i] - enc)
            if fe > sp[SP_FE_WINDOW, i]:
                bits |= _SWB_FE
            if fe <= ax[AX_TW, i]:
                bits |= _SWB_TR
        elif m == 9.0 or m == 10.0:
            bits |= _SWB_FOLLOWS
        if st[ST_SAT, i] != 0.0 or ax[AX_CLAMPED, i] != 0.0:
            bits |= _SWB_IL
        tx[j, TX_SW, i] = bits
        tx[j, TX_POS, i] = enc
        c = np.rint(qd[i] * prm[PRM_KC, i])
        tx[j, TX_VEL, i] = min(max(c, -2147483648.0), 2147483647.0)
        c = np.rint(st[ST_TAU_M, i] * ax[AX_PERMILLE, i])
        tx[j, TX_TQ, i] = min(max(c, -32768.0), 32767.0)


@njit(inline="always")
def cycle_period(steps, h, sp, prm, st, q, qd, qdd, ext, rot, pos, inertia, armature, gravity,
                 viscous, coulomb_mean, coulomb_half, inv_smoothing, tau, drive,
                 ws):  # pragma: no cover - compiled
    """``steps`` inner steps with every brake open: drive loops → friction → ABA →
    semi-implicit Euler (``st``, ``q``, ``qd``, ``qdd`` in place); the last joint torques in
    ``tau`` (n,) N·m; ``drive``, ``ws`` scratch."""
    n = q.shape[0]
    for _ in range(steps):
        drive_step(h, sp, prm, st, q, qd)
        for i in range(n):
            t = st[ST_OUT, i]
            tau[i] = t
            # friction: viscous·q̇ + (mean + half·t)·t, t = tanh(q̇/ε) (as :func:`friction`)
            th = math.tanh(qd[i] * inv_smoothing)
            fr = viscous[i] * qd[i] + (coulomb_mean[i] + coulomb_half[i] * th) * th
            drive[i] = (t + ext[i]) - fr
        aba_into(q, qd, drive, rot, pos, inertia, armature, gravity, ws, qdd)
        for i in range(n):
            qd[i] = qd[i] + h * qdd[i]
        for i in range(n):
            q[i] = q[i] + h * qd[i]


@njit(inline="always")
def cycle_tripped(ax, cfg, st):  # pragma: no cover - compiled
    """The drives' supervision would act at the end of this cycle (DriveSystem._supervise: a
    following error trip; with ``cfg[CFG_LIMITS]`` a position outside its software limits)."""
    limits = cfg[CFG_LIMITS] != 0.0
    trip = False
    for i in range(st.shape[1]):
        if st[ST_FE_TRIPPED, i] != 0.0:
            trip = True
        if limits and not (ax[AX_POS_LO, i] <= st[ST_ENC, i] <= ax[AX_POS_HI, i]):
            trip = True
    return trip


@njit(inline="always")
def cycle_account(j, times, hub, costs, n_tpdo, n_rpdo, master_hb, drive_hb,
                  after):  # pragma: no cover - compiled
    """Cycle ``j``'s frames on the hub, in wire order: SYNC, the TPDO burst, the master's
    heartbeat if ``master_hb[j]``, the RPDOs, then after the period the drives' heartbeats
    ``drive_hb[j]`` (``costs`` rows: SYNC, n_tpdo TPDOs, n_rpdo RPDOs, master heartbeat, one per
    axis; ``after`` False: not those heartbeats, the Python supervision then sends them).
    Each frame as LockstepChannel.submit times it (from when the bus is free; a batch of
    ``account`` is the same: its frames follow each other); the SYNC closes the cycle."""
    now = times[j]
    f_mhb = 1 + n_tpdo + n_rpdo
    last_rpdo = n_tpdo + 1 + n_rpdo
    for p in range(last_rpdo + 1 + (drive_hb.shape[1] if after else 0)):
        t = now
        if p <= n_tpdo:
            f = p
        elif p == n_tpdo + 1:
            if not master_hb[j]:
                continue
            f = f_mhb
        elif p <= last_rpdo:
            f = p - 1
        else:
            i = p - last_rpdo - 1
            if not drive_hb[j, i]:
                continue
            f = f_mhb + 1 + i
            t = times[j + 1]
        start = hub[HUB_CURSOR] if hub[HUB_CURSOR] > t else t
        if p == 0 and hub[HUB_START] == hub[HUB_START]:  # (NaN: no cycle started yet)
            period = start - hub[HUB_START]
            hub[HUB_S_FRAMES] = hub[HUB_FRAMES]
            hub[HUB_S_BITS] = hub[HUB_BITS]
            hub[HUB_S_BUSY] = hub[HUB_BUSY]
            hub[HUB_S_PERIOD] = period
            hub[HUB_CLOSED] = 1.0
            load = hub[HUB_BUSY] / period if period > 0 else 0.0
            if load > hub[HUB_MAX_LOAD]:
                hub[HUB_MAX_LOAD] = load
        if p == 0:
            hub[HUB_START] = start
            hub[HUB_FRAMES] = 0.0
            hub[HUB_BITS] = 0.0
            hub[HUB_BUSY] = 0.0
        hub[HUB_CURSOR] = start + costs[f, 0]
        hub[HUB_BUSY] += costs[f, 0]
        hub[HUB_BITS] += costs[f, 1]
        hub[HUB_FRAMES] += 1.0
        hub[HUB_TOTAL] += 1.0
        if p == n_tpdo or p > last_rpdo:  # the TPDO burst's end, a drive's heartbeat
            hub[HUB_STAMP] = hub[HUB_CURSOR]


@njit(cache=True, nogil=True)
def run_cycles(k, steps, h, times, sp, prm, st, q, qd, qdd, ext, rot, pos, inertia, armature,
               gravity, viscous, coulomb_mean, coulomb_half, inv_smoothing, rx, ax, cfg, tx,
               hub, costs, n_tpdo, n_rpdo, master_hb, drive_hb):  # pragma: no cover - compiled
    """Up to ``k`` whole lock-step bus cycles of the drives in the steady state (every axis in
    OPERATION ENABLED, in the same cyclic mode, every brake open), each as the Python path does
    it: at SYNC ``j`` (time ``times[j]`` s) latch the RPDO values ``rx[j]``
    (:func:`cycle_latch`), record the TPDO values into ``tx[j]`` (:func:`cycle_tpdo`), run
    ``steps`` inner steps of drives and plant (:func:`cycle_period`; the joint torques after it
    into ``tx[j, TX_TAU]``), and account the cycle's frames on the hub (:func:`cycle_account`).

    When the drives' supervision would act at the end of a cycle (:func:`cycle_tripped`) the
    block ends with it: its frames up to the RPDOs are accounted, ``cfg[CFG_TRIPPED]`` is set,
    and the rest of that cycle (the supervision, its heartbeats) is left to the Python path
    (``DriveSystem.supervise_after``). Returns the number of cycles run.
    ``cfg[CFG_PLAIN]``: one period only (``k`` = 1; no SYNC work, check or frames). Every array
    argument but the constants is updated in place."""
    n = q.shape[0]
    tau = np.empty(n)
    drive = np.empty(n)
    ws = np.empty((n, WS_PER_BODY))
    plain = cfg[CFG_PLAIN] != 0.0
    cfg[CFG_TRIPPED] = 0.0
    for j in range(k):
        if not plain:
            cycle_latch(j, rx, ax, cfg, sp, st)
            cycle_tpdo(j, ax, sp, prm, st, qd, tx)
        # (one call site: the period's code is inlined once)
        cycle_period(steps, h, sp, prm, st, q, qd, qdd, ext, rot, pos, inertia, armature,
                     gravity, viscous, coulomb_mean, coulomb_half, inv_smoothing, tau, drive, ws)
        for i in range(n):
            tx[j, TX_TAU, i] = tau[i]
        if plain:
            continue
        tripped = cycle_tripped(ax, cfg, st)
        cycle_account(j, times, hub, costs, n_tpdo, n_rpdo, master_hb, drive_hb, not tripped)
        if tripped:
            cfg[CFG_TRIPPED] = 1.0
            return j + 1
    return k

_PLAIN = {}


def run_period(steps, h, sp, prm, st, q, qd, qdd, ext, rot, pos, inertia, armature, gravity,
               viscous, coulomb_mean, coulomb_half, inv_smoothing):
    """``steps`` inner steps with every brake open: drive loops → friction → ABA → semi-implicit
    Euler, updating ``st``, ``q``, ``qd``, ``qdd`` (n,) in place; ``ext`` (n,) N·m is added to
    the drives' joint torques. Returns the last joint torques (n,) N·m. (:func:`run_cycles`'
    PLAIN case: one compiled kernel serves both, so a fresh install compiles the period once.)"""
    n = q.shape[0]
    spare = _PLAIN.get(n)
    if spare is None:  # the arrays of the parts a plain period does not touch, made once
        cfg = np.zeros(N_CFG)
        cfg[CFG_PLAIN] = 1.0
        spare = _PLAIN[n] = (np.zeros(2), np.zeros((1, N_RX, n)), np.zeros((N_AX, n)), cfg,
                             np.zeros(N_HUB), np.zeros((1, 2)), np.zeros(1, dtype=np.bool_),
                             np.zeros((1, n), dtype=np.bool_))
    times, rx, ax, cfg, hub, costs, mb, db = spare
    tx = np.empty((1, N_TX, n))
    run_cycles(1, steps, h, times, sp, prm, st, q, qd, qdd, ext, rot, pos, inertia, armature,
               gravity, viscous, coulomb_mean, coulomb_half, inv_smoothing, rx, ax, cfg, tx, hub,
               costs, 0, 0, mb, db)
    return tx[0, TX_TAU].copy()
