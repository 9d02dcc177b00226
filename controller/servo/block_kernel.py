"""The fused block loop of the torque laws: the drives' cycle parts (:mod:`vrc.drives.kernel`)
and the compiled joint laws (:mod:`vrc.controller.servo.law_kernels`) in one compiled call per
block of bus cycles (see :mod:`vrc.controller.servo.block`). Here, not in drives/, because it
calls both packages' code; imported (and compiled, cached) only when a torque law runs in blocks.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from vrc.controller.servo import law_kernels
from vrc.drives import kernel


@njit(cache=True, nogil=True)
def torque_cycles(k, steps, h, times, sp, prm, st, q, qd, qdd, ext, rot, pos, inertia,
                  armature, gravity, viscous, coulomb_mean, coulomb_half, inv_smoothing, rx,
                  ax, cfg, tx, hub, costs, n_tpdo, n_rpdo, master_hb, drive_hb, law_cfg,
                  body, coef, lead, r_q, r_qd, r_qdd, ws, sc, cpr, ppn, taus,
                  sent):  # pragma: no cover - compiled
    """Up to ``k`` whole bus cycles of a torque law (PD + gravity, computed torque) in the
    steady state, each as the cycle-by-cycle path does it: the drives latch the RPDOs and give
    their TPDO values (``kernel.cycle_latch``, ``cycle_tpdo``), the master decodes q, q̇
    (increments / ``cpr``), the compiled law computes the torque (n,) N·m from the reference
    rows ``r_q[j]``, ``r_qd[j]``, ``r_qdd[j]`` and that feedback extrapolated ``lead`` s
    (law_kernels, the law's arrays ``law_cfg``, ``body``, ``coef``, ``ws``, ``sc``), the master
    encodes it (‰ = rint(τ·``ppn``), INTEGER16; into ``sent[j]``, the torque into ``taus[j]``),
    latched at the next SYNC; drives and plant run the period, the hub accounts the frames
    (``kernel.cycle_account``). The other arguments and the end of a block where the drives'
    supervision acts: as ``kernel.run_cycles``; a cycle whose torque is not finite is left
    to the Python path untouched. Returns the number of cycles run."""
    n = q.shape[0]
    tau = np.empty(n)
    drive = np.empty(n)
    aws = np.empty((n, kernel.WS_PER_BODY))
    f_q = np.empty(n)
    f_qd = np.empty(n)
    cmd = np.empty(n)
    ct = int(law_cfg[law_kernels.CFG_LAW]) == law_kernels.LAW_COMPUTED_TORQUE
    cfg[kernel.CFG_TRIPPED] = 0.0
    for j in range(k):
        # (in CST the TPDO values do not depend on what the SYNC latches: the law first, so
        # that a cycle whose torque is not finite is left untouched to the Python path)
        kernel.cycle_tpdo(j, ax, sp, prm, st, qd, tx)
        # the master's decoding (CycleFeedback: q, q̇ from position and velocity actual)
        for i in range(n):
            f_q[i] = tx[j, kernel.TX_POS, i] / cpr[i]
            f_qd[i] = tx[j, kernel.TX_VEL, i] / cpr[i]
        if ct:
            law_kernels.computed_torque(law_cfg, body, coef, lead, r_q[j], r_qd[j], r_qdd[j],
                                        f_q, f_qd, ws, sc, cmd)
        else:
            law_kernels.pd_gravity_torque(law_cfg, body, coef, lead, r_q[j], r_qd[j], r_qdd[j],
                                          f_q, f_qd, ws, sc, cmd)
        for i in range(n):
            if not math.isfinite(cmd[i]):
                return j
        kernel.cycle_latch(j, rx, ax, cfg, sp, st)
        for i in range(n):  # the master's encoding: ‰, rounded half to even, INTEGER16
            c = np.rint(cmd[i] * ppn[i])
            sent[j, i] = min(max(c, -32768.0), 32767.0)
            taus[j, i] = cmd[i]
            if j + 1 < k:
                rx[j + 1, kernel.RX_T_TARGET, i] = sent[j, i]
        kernel.cycle_period(steps, h, sp, prm, st, q, qd, qdd, ext, rot, pos, inertia,
                            armature, gravity, viscous, coulomb_mean, coulomb_half,
                            inv_smoothing, tau, drive, aws)
        for i in range(n):
            tx[j, kernel.TX_TAU, i] = tau[i]
        tripped = kernel.cycle_tripped(ax, cfg, st)
        kernel.cycle_account(j, times, hub, costs, n_tpdo, n_rpdo, master_hb, drive_hb,
                             not tripped)
        if tripped:
            cfg[kernel.CFG_TRIPPED] = 1.0
            return j + 1
    return k
