"""The drives' inner loops for all axes, stepped together at the inner-loop rate.

Motor side: CSP position P (on the linearly interpolated demand, encoder-quantized feedback) →
velocity PI with anti-windup (conditional integration) → torque command saturated at the torque
limits → first-order torque lag (exact discretization exp(−h/T)). CSV feeds the velocity PI
directly; CST feeds the torque command. Quick stop and fault reaction ramp the velocity
reference to zero at the quick-stop deceleration.

Why plain Python floats and lists rather than NumPy: for n = 6 joints a NumPy version of this
step measured 14 µs (about 40 ufunc calls of ~0.4 µs on tiny arrays), the scalar loop 3.9 µs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from vrc.drives.axis import AxisParams
from vrc.drives.cia402 import OpMode

CSP, CSV, CST = int(OpMode.CSP), int(OpMode.CSV), int(OpMode.CST)
# per-axis loop code
OFF, RUN_CSP, RUN_CSV, RUN_CST, STOP = 0, 1, 2, 3, 4


class ServoLoops:
    """State and parameters of the n axes' inner loops (lists of length n, motor side).

    Set-points (written by the drive nodes): ``p_prev``/``p_target`` [increments],
    ``v_target``/``v_off`` [motor rad/s], ``t_target``/``t_off`` [motor N·m]; limits
    ``lim_pos``/``lim_neg`` [motor N·m, ≥ 0]; ``mode`` (0x6061 value), ``active`` (following
    set-points: OPERATION ENABLED), ``stopping`` (quick stop / fault reaction ramp), ``powered``
    (torque produced, brake open). Call :meth:`reconfigure` after changing the last four.
    """

    def __init__(self, params: Sequence[AxisParams], h: float) -> None:
        n = len(params)
        self.n = n
        self.h = h
        self.gear = [float(p.gear_ratio) for p in params]
        self.kc = [p.counts_per_rad for p in params]  # increments per joint rad
        self.cm = [2 * math.pi / p.encoder_counts for p in params]  # motor rad per increment
        self.pos_kp = [float(p.pos_kp) for p in params]
        self.vel_kp = [float(p.vel_kp) for p in params]
        self.vel_ki = [float(p.vel_ki) for p in params]
        self.kpcm = [p.pos_kp * 2 * math.pi / p.encoder_counts for p in params]
        self.kpki = [p.vel_kp * p.vel_ki for p in params]
        self.peak = [float(p.peak_torque) for p in params]
        self.decel_h = [p.decel * h for p in params]
        self.a_lag = [
            math.exp(-h / p.torque_time_constant) if p.torque_time_constant > 0 else 0.0
            for p in params
        ]

        def z(value: float = 0.0) -> list:
            return [value] * n

        self.mode = z(0)
        self.active = z(False)
        self.stopping = z(False)
        self.powered = z(False)
        self.p_prev = z()
        self.p_target = z()
        self.v_target = z()
        self.v_off = z()
        self.t_target = z()
        self.t_off = z()
        self.t_since = z()
        self.t_ip = z(0.004)
        self.lim_pos = list(self.peak)
        self.lim_neg = list(self.peak)
        self.integ = z()
        self.tau_m = z()
        self.tau_cmd = z()
        self.stop_ref = z()
        self.p_dem = z()
        self.enc = z()
        self.saturated = z(False)
        self.pos_lo = z(-math.inf)  # software position limits, increments
        self.pos_hi = z(math.inf)
        self.fe_window = z(math.inf)  # increments
        self.fe_timeout = z(0.01)  # s
        self.fe_timer = z()
        self.fe_tripped = z(False)
        self.code = z(OFF)
        self.out = z()  # joint torque of the last step
        self.all_cst = False
        self.any_powered = False
        self.reconfigure()

    def reconfigure(self) -> None:
        """Recompute each axis' loop code after a change of mode/active/stopping/powered."""
        codes = []
        for i in range(self.n):
            if not self.powered[i]:
                codes.append(OFF)
            elif self.stopping[i]:
                codes.append(STOP)
            elif not self.active[i]:
                codes.append(OFF)
            else:
                codes.append({CSP: RUN_CSP, CSV: RUN_CSV, CST: RUN_CST}.get(self.mode[i], OFF))
        self.code = codes
        self.all_cst = all(c == RUN_CST for c in codes)
        self.any_powered = any(c != OFF for c in codes)

    def latch(self, i: int) -> None:
        """Start a new interpolation interval of axis ``i`` from where the demand is now."""
        self.p_prev[i] = self.p_dem[i]
        self.t_since[i] = 0.0

    def hold_here(self, i: int, counts: float) -> None:
        """Make axis ``i``'s position demand equal ``counts`` and clear its integrator."""
        self.p_prev[i] = self.p_target[i] = self.p_dem[i] = counts
        self.integ[i] = 0.0
        self.fe_timer[i] = 0.0

    def step(self, q: list, qd: list) -> list:
        """Advance every axis one inner step h for plant state ``q``, ``qd`` (joint rad, rad/s,
        lists of n); returns the joint torques (list of n, N·m)."""
        h = self.h
        kc = self.kc
        enc_l = self.enc
        p_dem = self.p_dem
        tau_m = self.tau_m
        tau_cmd = self.tau_cmd
        out = self.out
        gear = self.gear
        lim_pos = self.lim_pos
        lim_neg = self.lim_neg
        a_lag = self.a_lag
        saturated = self.saturated
        t_target = self.t_target
        t_off = self.t_off
        if self.all_cst:  # computed-torque fast path: torque lag and saturation only
            for i in range(self.n):
                enc = round(q[i] * kc[i])
                enc_l[i] = p_dem[i] = enc
                tc = t_target[i] + t_off[i]
                hi = lim_pos[i]
                lo = -lim_neg[i]
                if tc > hi:
                    tcs, sat = hi, True
                elif tc < lo:
                    tcs, sat = lo, True
                else:
                    tcs, sat = tc, False
                saturated[i] = sat
                tau_cmd[i] = tcs
                t = tcs + (tau_m[i] - tcs) * a_lag[i]
                tau_m[i] = t
                out[i] = t * gear[i]
            return out
        code_l = self.code
        integ = self.integ
        vel_kp = self.vel_kp
        kpki = self.kpki
        for i in range(self.n):
            code = code_l[i]
            enc = round(q[i] * kc[i])
            enc_l[i] = enc
            if code == OFF:
                tau_m[i] = tau_cmd[i] = out[i] = 0.0
                p_dem[i] = enc
                saturated[i] = False
                continue
            if code == RUN_CST:
                p_dem[i] = enc
                tc = t_target[i] + t_off[i]
                e = 0.0
            else:
                if code == RUN_CSP:
                    ts = self.t_since[i]
                    tip = self.t_ip[i]
                    pp = self.p_prev[i]
                    pd = pp + (self.p_target[i] - pp) * (ts / tip if ts < tip else 1.0)
                    self.t_since[i] = ts + h
                    p_dem[i] = pd
                    dev = pd - enc
                    w_ref = self.kpcm[i] * dev + self.v_off[i]
                    if abs(dev) > self.fe_window[i]:
                        self.fe_timer[i] += h
                        if self.fe_timer[i] > self.fe_timeout[i]:
                            self.fe_tripped[i] = True
                    else:
                        self.fe_timer[i] = 0.0
                    off = t_off[i]
                elif code == RUN_CSV:
                    p_dem[i] = enc
                    w_ref = self.v_target[i] + self.v_off[i]
                    off = t_off[i]
                else:  # STOP: ramp the speed reference to zero, no feed-forward
                    p_dem[i] = enc
                    s = self.stop_ref[i]
                    dh = self.decel_h[i]
                    s = (s - dh if s > dh else 0.0) if s > 0 else (s + dh if s < -dh else 0.0)
                    self.stop_ref[i] = s
                    w_ref = s
                    off = 0.0
                e = w_ref - qd[i] * gear[i]
                tc = vel_kp[i] * e + kpki[i] * integ[i] + off
            hi = lim_pos[i]
            lo = -lim_neg[i]
            if tc > hi:
                tcs, sat = hi, True
            elif tc < lo:
                tcs, sat = lo, True
            else:
                tcs, sat = tc, False
            # anti-windup: integrate unless saturated in the direction the error pushes
            if code != RUN_CST and (not sat or (tc > tcs) != (e > 0)):
                integ[i] += e * h
            saturated[i] = sat
            tau_cmd[i] = tcs
            t = tcs + (tau_m[i] - tcs) * a_lag[i]
            tau_m[i] = t
            out[i] = t * gear[i]
        return out
