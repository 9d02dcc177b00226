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
second process loads it instead of compiling.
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


@njit(cache=True)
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


@njit(cache=True)
def aba(q, qd, tau, rot, pos, inertia, armature, gravity):  # pragma: no cover - compiled
    """Joint accelerations (n,) of a revolute-Z serial chain under joint torques ``tau`` (n,)
    (friction already subtracted): Featherstone's articulated-body algorithm in Pinocchio's
    arrangement (gravity as a base acceleration −g, armature added to the joint's D)."""
    n = q.shape[0]
    # X[i]: 6×6 motion transform parent → child, (linear, angular) order
    X = np.zeros((n, 6, 6))
    v = np.zeros((n, 6))
    c = np.zeros((n, 6))
    pa = np.zeros((n, 6))
    Ia = np.empty((n, 6, 6))
    R = np.empty((3, 3))
    for i in range(n):
        cq = math.cos(q[i])
        sq = math.sin(q[i])
        # R = rot_i · Rz(q_i): child axes in the parent; p = pos_i
        for r in range(3):
            a0 = rot[i, r, 0]
            a1 = rot[i, r, 1]
            R[r, 0] = a0 * cq + a1 * sq
            R[r, 1] = -a0 * sq + a1 * cq
            R[r, 2] = rot[i, r, 2]
        px = pos[i, 0]
        py = pos[i, 1]
        pz = pos[i, 2]
        # X = [[Rᵀ, −Rᵀ[p]×], [0, Rᵀ]]
        for r in range(3):
            for k in range(3):
                rt = R[k, r]
                X[i, r, k] = rt
                X[i, 3 + r, 3 + k] = rt
            # row r of −Rᵀ[p]×: −Σ_k R[k,r]·[p]×[k, :]
            r0 = R[0, r]
            r1 = R[1, r]
            r2 = R[2, r]
            # [p]× = [[0,-pz,py],[pz,0,-px],[-py,px,0]]
            X[i, r, 3] = -(r1 * pz - r2 * py)
            X[i, r, 4] = -(-r0 * pz + r2 * px)
            X[i, r, 5] = -(r0 * py - r1 * px)
        # velocity
        for r in range(6):
            acc = 0.0
            if i > 0:
                for k in range(6):
                    acc += X[i, r, k] * v[i - 1, k]
            v[i, r] = acc
        v[i, 5] += qd[i]
        # bias acceleration c = v × (S q̇), S q̇ = (0,0,0, 0,0,q̇)
        w = qd[i]
        c[i, 0] = v[i, 1] * w
        c[i, 1] = -v[i, 0] * w
        c[i, 2] = 0.0
        c[i, 3] = v[i, 4] * w
        c[i, 4] = -v[i, 3] * w
        c[i, 5] = 0.0
        # pA = v ×* (I v)
        Iv = np.zeros(6)
        for r in range(6):
            acc = 0.0
            for k in range(6):
                Ia[i, r, k] = inertia[i, r, k]
                acc += inertia[i, r, k] * v[i, k]
            Iv[r] = acc
        vl0, vl1, vl2 = v[i, 0], v[i, 1], v[i, 2]
        va0, va1, va2 = v[i, 3], v[i, 4], v[i, 5]
        fl0, fl1, fl2 = Iv[0], Iv[1], Iv[2]
        fa0, fa1, fa2 = Iv[3], Iv[4], Iv[5]
        pa[i, 0] = va1 * fl2 - va2 * fl1
        pa[i, 1] = va2 * fl0 - va0 * fl2
        pa[i, 2] = va0 * fl1 - va1 * fl0
        pa[i, 3] = va1 * fa2 - va2 * fa1 + vl1 * fl2 - vl2 * fl1
        pa[i, 4] = va2 * fa0 - va0 * fa2 + vl2 * fl0 - vl0 * fl2
        pa[i, 5] = va0 * fa1 - va1 * fa0 + vl0 * fl1 - vl1 * fl0
    U = np.empty((n, 6))
    Dinv = np.empty(n)
    u = np.empty(n)
    tmp = np.empty((6, 6))
    for i in range(n - 1, -1, -1):
        for r in range(6):
            U[i, r] = Ia[i, r, 5]
        d = U[i, 5] + armature[i]
        Dinv[i] = 1.0 / d
        u[i] = tau[i] - pa[i, 5]
        if i == 0:
            break
        # Ia_a = Ia − U Uᵀ / D ; pa_a = pA + Ia_a c + U u / D
        for r in range(6):
            for k in range(6):
                Ia[i, r, k] -= U[i, r] * U[i, k] * Dinv[i]
        ud = u[i] * Dinv[i]
        f = np.empty(6)
        for r in range(6):
            acc = pa[i, r] + U[i, r] * ud
            for k in range(6):
                acc += Ia[i, r, k] * c[i, k]
            f[r] = acc
        # parent: Ia_p += Xᵀ Ia_a X ; pA_p += Xᵀ f
        for r in range(6):
            for k in range(6):
                acc = 0.0
                for m in range(6):
                    acc += Ia[i, r, m] * X[i, m, k]
                tmp[r, k] = acc
        for r in range(6):
            for k in range(6):
                acc = 0.0
                for m in range(6):
                    acc += X[i, m, r] * tmp[m, k]
                Ia[i - 1, r, k] += acc
            acc = 0.0
            for m in range(6):
                acc += X[i, m, r] * f[m]
            pa[i - 1, r] += acc
    qdd = np.empty(n)
    a = np.zeros(6)
    a_prev = np.zeros(6)
    a_prev[0] = -gravity[0]
    a_prev[1] = -gravity[1]
    a_prev[2] = -gravity[2]
    for i in range(n):
        for r in range(6):
            acc = c[i, r]
            for k in range(6):
                acc += X[i, r, k] * a_prev[k]
            a[r] = acc
        ua = 0.0
        for r in range(6):
            ua += U[i, r] * a[r]
        qi = Dinv[i] * u[i] - Dinv[i] * ua
        qdd[i] = qi
        a[5] += qi
        for r in range(6):
            a_prev[r] = a[r]
    return qdd


@njit(cache=True)
def friction(qd, viscous, coulomb_mean, coulomb_half, inv_smoothing):  # pragma: no cover
    """Joint friction (n,) N·m: viscous·q̇ + (mean + half·t)·t, t = tanh(q̇/ε)."""
    n = qd.shape[0]
    out = np.empty(n)
    for i in range(n):
        t = math.tanh(qd[i] * inv_smoothing)
        out[i] = viscous[i] * qd[i] + (coulomb_mean[i] + coulomb_half[i] * t) * t
    return out


@njit(cache=True)
def run_period(steps, h, sp, prm, st, q, qd, qdd, ext, rot, pos, inertia, armature, gravity,
               viscous, coulomb_mean, coulomb_half, inv_smoothing):  # pragma: no cover
    """``steps`` inner steps with every brake open: drive loops → friction → ABA → semi-implicit
    Euler, updating ``st``, ``q``, ``qd``, ``qdd`` (n,) in place; ``ext`` (n,) N·m is added to
    the drives' joint torques. Returns the last joint torques (n,) N·m."""
    n = q.shape[0]
    tau = np.empty(n)
    for _ in range(steps):
        drive_step(h, sp, prm, st, q, qd)
        for i in range(n):
            tau[i] = st[ST_OUT, i]
        fr = friction(qd, viscous, coulomb_mean, coulomb_half, inv_smoothing)
        drive = np.empty(n)
        for i in range(n):
            drive[i] = (tau[i] + ext[i]) - fr[i]
        acc = aba(q, qd, drive, rot, pos, inertia, armature, gravity)
        for i in range(n):
            qdd[i] = acc[i]
            qd[i] = qd[i] + h * acc[i]
        for i in range(n):
            q[i] = q[i] + h * qd[i]
    return tau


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
    drive_step(1e-3, sp, prm, st, one * 0.0, one * 0.0)
    aba(one * 0.0, one * 0.0, one, rot, np.zeros((1, 3)), eye, one, np.zeros(3))
    run_period(1, 1e-3, sp, prm, st, one * 0.0, one * 0.0, one * 0.0, one * 0.0, rot,
               np.zeros((1, 3)), eye, one, np.zeros(3), one, one, one, 1.0)
    _warm = True
