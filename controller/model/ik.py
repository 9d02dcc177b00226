"""Inverse kinematics: closed forms for the planar 2R arm and 6R arms with a spherical wrist,
damped least squares for anything else.

The closed forms work on DH angles θ = q + offset and return every branch; :class:`IkSolver`
then picks the branch the configuration string asks for (or the one nearest the seed), applies
turn flags and joint limits. Conventions of the flags: :mod:`controller.model.config`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np
from vrc.controller.errors import UnreachableError
from vrc.controller.model.config import Config, format_config, turn_of
from vrc.controller.model.spec import RobotSpec

__all__ = ["IkSolver", "kinematic_class"]

_TWO_PI = 2.0 * math.pi
_EPS = 1e-9
_HALF_PI = math.pi / 2


def _is(value: float, target: float) -> bool:
    return abs(value - target) < 1e-12


def kinematic_class(spec: RobotSpec) -> str:
    """'planar2r', 'spherical6r' or 'general' for a robot spec."""
    j = spec.joints
    if len(j) == 2 and _is(j[0].alpha, 0.0) and _is(j[1].alpha, 0.0):
        return "planar2r"
    if len(j) == 6:
        right = [_is(abs(j[k].alpha), _HALF_PI) for k in (0, 2, 3, 4)]
        if all(right) and _is(j[1].alpha, 0.0) and all(
            _is(v, 0.0) for v in (j[3].a, j[4].a, j[4].d)
        ):
            return "spherical6r"
    return "general"


def _wrap(angle: float) -> float:
    """Angle in [−π, π)."""
    return (angle + math.pi) % _TWO_PI - math.pi


class _Planar2R:
    """Seed 001's closed form for the 2R arm in the x–y plane.

    Only the tool position is solved for: a planar 2R arm cannot choose its heading, which is
    θ1 + θ2 (plus the tool's), so the orientation of the requested pose is ignored.
    """

    def __init__(self, spec: RobotSpec):
        self.a1, self.a2 = spec.joints[0].a, spec.joints[1].a
        self.offsets = (spec.joints[0].offset, spec.joints[1].offset)
        self.tool_xy = np.array(spec.tool_xyz[:2])

    def branches(self, pose: np.ndarray, cfg: Config | None = None
                 ) -> list[tuple[tuple[float, ...], tuple[bool, bool, bool]]]:
        # The tool point is a fixed offset in the flange frame; fold it into link 2.
        tx, ty = self.tool_xy
        a2 = math.hypot(self.a2 + tx, ty)
        gamma = math.atan2(ty, self.a2 + tx)
        px, py = float(pose[0, 3]), float(pose[1, 3])
        a1 = self.a1
        r2 = px * px + py * py
        c2 = (r2 - a1 * a1 - a2 * a2) / (2 * a1 * a2)
        if abs(c2) > 1.0 + 1e-12:
            dist = math.sqrt(r2)
            if c2 > 0:
                raise UnreachableError(
                    f"out of reach by {1e3 * (dist - a1 - a2):.1f} mm "
                    f"(distance {1e3 * dist:.1f} mm, reach {1e3 * (a1 + a2):.1f} mm)")
            raise UnreachableError(f"inside the inner workspace boundary by "
                                   f"{1e3 * (abs(a1 - a2) - dist):.1f} mm")
        c2 = max(-1.0, min(1.0, c2))
        out = []
        for elbow in (False, True):
            s2 = -math.sqrt(1 - c2 * c2) if elbow else math.sqrt(1 - c2 * c2)
            # seed 001: c1 = ((a1 + a2 c2) px + a2 s2 py) / r²,
            #           s1 = ((a1 + a2 c2) py − a2 s2 px) / r²  (r² cancels in atan2)
            c1 = (a1 + a2 * c2) * px + a2 * s2 * py
            s1 = (a1 + a2 * c2) * py - a2 * s2 * px
            th1 = math.atan2(s1, c1)
            th2 = math.atan2(s2, c2) - gamma
            out.append(((th1 - self.offsets[0], th2 - self.offsets[1]), (False, elbow, False)))
        return out

    def flags(self, q: np.ndarray) -> tuple[bool, bool, bool]:
        tx, ty = self.tool_xy
        gamma = math.atan2(ty, self.a2 + tx)
        beta = q[1] + self.offsets[1] + gamma
        return (False, math.sin(beta) < 0, False)


class _SphericalWrist6R:
    """Closed form for 6R arms whose last three axes intersect (Pieper), all 8 branches."""

    def __init__(self, spec: RobotSpec):
        j = spec.joints
        self.d1, self.a1, self.s1 = j[0].d, j[0].a, math.sin(j[0].alpha)
        self.d23 = j[1].d + j[2].d
        self.a2 = j[1].a
        self.s3 = math.sin(j[2].alpha)
        d4p = j[3].d * self.s3
        self.a3 = j[2].a
        self.d4p = d4p
        self.l3 = math.hypot(j[2].a, d4p)
        self.phi = math.atan2(-d4p, j[2].a)
        self.s4, self.s5 = math.sin(j[3].alpha), math.sin(j[4].alpha)
        self.offsets = np.array([jt.offset for jt in j])
        self._offsets_list = self.offsets.tolist()
        # Last DH row's fixed part F = Tz(d6)·Tx(a6)·Rx(α6), then the tool.
        last = j[5]
        ca, sa = math.cos(last.alpha), math.sin(last.alpha)
        f = np.eye(4)
        f[:3, :3] = [[1, 0, 0], [0, ca, -sa], [0, sa, ca]]
        f[:3, 3] = (last.a, 0.0, last.d)
        self.flange_to_tool: np.ndarray | None = None
        self.f = f
        self.shoulder_offset = -self.s1 * self.d23

    def set_tool(self, tool: np.ndarray) -> None:
        # frame "5 turned by θ6" → tool = F · tool
        ft = self.f @ tool
        self.ft_rot_t = ft[:3, :3].T.copy()
        self.ft_pos = ft[:3, 3].copy()

    def _m(self, th1: float, th23: float, r6: list[list[float]]) -> list[list[float]]:
        """R03ᵀ · R6 as nested lists (plain floats: this is the IK hot path)."""
        c1, s1 = math.cos(th1), math.sin(th1)
        c23, s23 = math.cos(th23), math.sin(th23)
        sa1, sa3 = self.s1, self.s3
        # columns of R03 = Rz(θ1)·Rx(α1)·Rz(θ23)·Rx(α3), with cos α1 = cos α3 = 0
        ab = sa1 * sa3
        cols = ((c1 * c23, s1 * c23, sa1 * s23), (ab * s1, -ab * c1, 0.0),
                (sa3 * c1 * s23, sa3 * s1 * s23, -ab * c23))
        r0, r1, r2 = r6
        return [[x * r0[j] + y * r1[j] + z * r2[j] for j in range(3)] for x, y, z in cols]

    def branches(self, pose: np.ndarray, cfg: Config | None = None
                 ) -> Iterator[tuple[tuple[float, ...], tuple[bool, bool, bool]]]:
        """Every branch (θ − offset for the 6 joints, (S, E, W) flags) matching ``cfg``,
        lazily, front shoulder / upper elbow / unflipped wrist first."""
        want_s = None if cfg is None else cfg.shoulder
        want_e = None if cfg is None else cfg.elbow
        want_w = None if cfg is None else cfg.wrist
        r6 = pose[:3, :3] @ self.ft_rot_t  # rotation of DH frame 5 turned by θ6
        pw = pose[:3, 3] - r6 @ self.ft_pos  # wrist centre
        px, py, pz = float(pw[0]), float(pw[1]), float(pw[2])
        r = math.hypot(px, py)
        dsh = self.shoulder_offset
        if r < abs(dsh) - 1e-12 or r < 1e-12:
            raise UnreachableError(
                f"wrist centre {1e3 * r:.1f} mm from axis 1 is inside the shoulder offset "
                f"({1e3 * abs(dsh):.1f} mm): shoulder singularity")
        psi = math.atan2(py, px)
        delta = math.asin(max(-1.0, min(1.0, dsh / r)))
        produced = 0
        failures: list[str] = []  # why a shoulder branch has no solution
        rl = r6.tolist()
        for shoulder in (False, True):
            if want_s is not None and shoulder != want_s:
                continue
            th1 = psi - delta if not shoulder else psi - math.pi + delta
            c1, s1 = math.cos(th1), math.sin(th1)
            x1 = c1 * px + s1 * py - self.a1
            y1 = (pz - self.d1) / self.s1
            a2, l3 = self.a2, self.l3
            dist2 = x1 * x1 + y1 * y1
            cb = (dist2 - a2 * a2 - l3 * l3) / (2 * a2 * l3)
            if abs(cb) > 1.0 + 1e-12:
                dist = math.sqrt(dist2)
                if cb > 0:
                    failures.append(
                        f"out of reach by {1e3 * (dist - a2 - l3):.1f} mm (wrist centre "
                        f"{1e3 * dist:.1f} mm from the shoulder, "
                        f"arm reach {1e3 * (a2 + l3):.1f} mm)")
                else:
                    failures.append(
                        f"too close to the shoulder by {1e3 * (abs(a2 - l3) - dist):.1f} mm")
                continue
            cb = max(-1.0, min(1.0, cb))
            for elbow in (False, True):
                if want_e is not None and elbow != want_e:
                    continue
                sb = -math.sqrt(1 - cb * cb) if elbow else math.sqrt(1 - cb * cb)
                th2 = math.atan2(y1, x1) - math.atan2(l3 * sb, a2 + l3 * cb)
                beta = math.atan2(sb, cb)
                th3 = beta - self.phi
                m = self._m(th1, th2 + th3, rl)
                c5 = -self.s4 * self.s5 * m[2][2]
                s5abs = math.sqrt(max(0.0, 1 - c5 * c5))
                for wrist in (False, True):
                    if want_w is not None and wrist != want_w:
                        continue
                    s5 = -s5abs if wrist else s5abs
                    th5 = math.atan2(s5, c5)
                    if s5abs > 1e-10:
                        sg = self.s5 * (1.0 if s5 > 0 else -1.0)
                        th4 = math.atan2(m[1][2] * sg, m[0][2] * sg)
                        sg6 = self.s4 * (1.0 if s5 > 0 else -1.0)
                        th6 = math.atan2(-m[2][1] * sg6, m[2][0] * sg6)
                    else:
                        # Wrist singular: only θ4 ± θ6 is defined; keep θ4 = 0 and put it all in θ6.
                        th4 = 0.0
                        th6 = self._theta6(np.array(m), th4, th5)
                    o = self._offsets_list
                    produced += 1
                    yield ((th1 - o[0], th2 - o[1], th3 - o[2], th4 - o[3], th5 - o[4], th6 - o[5]),
                           (shoulder, elbow, wrist))
        if not produced and failures:
            # every requested shoulder branch fails: report the first (the front one if asked)
            raise UnreachableError(failures[0])

    def _theta6(self, m: np.ndarray, th4: float, th5: float) -> float:
        def rzrx(theta: float, salpha: float) -> np.ndarray:
            c, s = math.cos(theta), math.sin(theta)
            return np.array([[c, 0.0, salpha * s], [s, 0.0, -salpha * c], [0.0, salpha, 0.0]])

        x = (rzrx(th4, self.s4) @ rzrx(th5, self.s5)).T @ m
        return math.atan2(x[1, 0], x[0, 0])

    def flags(self, q: np.ndarray) -> tuple[bool, bool, bool]:
        th = q + self.offsets
        th2, th3 = float(th[1]), float(th[2])
        # wrist centre projected on the arm direction (cos θ1, sin θ1): frame-1 x plus a1
        c23, s23 = math.cos(th2 + th3), math.sin(th2 + th3)
        x1 = self.a2 * math.cos(th2) + self.a3 * c23 + self.d4p * s23
        forward = self.a1 + x1
        beta = th3 + self.phi
        return (forward < 0.0, math.sin(beta) < 0.0, math.sin(float(th[4])) < 0.0)


class IkSolver:
    """Branch selection, turn flags and joint limits on top of a closed form or DLS.

    Args:
        spec: the robot description.
        fk: forward kinematics q (n,) → tool pose (4, 4).
        jacobian: q (n,) → geometric Jacobian (6, n) [v; ω] in the base frame.
        tool: tool frame (4, 4) relative to the flange.
    """

    def __init__(self, spec: RobotSpec, fk: Callable[[np.ndarray], np.ndarray],
                 jacobian: Callable[[np.ndarray], np.ndarray], tool: np.ndarray):
        self.spec = spec
        self.kind = kinematic_class(spec)
        self.fk = fk
        self.jacobian = jacobian
        self.q_min = np.array([j.q_min for j in spec.joints])
        self.q_max = np.array([j.q_max for j in spec.joints])
        self.names = [j.name for j in spec.joints]
        self._q_min_list = self.q_min.tolist()
        self._q_max_list = self.q_max.tolist()
        if self.kind == "planar2r":
            self.closed = _Planar2R(spec)
        elif self.kind == "spherical6r":
            self.closed = _SphericalWrist6R(spec)
            self.closed.set_tool(tool)
        else:
            self.closed = None

    # -- configuration ----------------------------------------------------------------------
    def config_of(self, q: np.ndarray) -> str:
        """PDL2 configuration string of a joint vector (n,) rad."""
        q = np.asarray(q, dtype=float)
        shoulder, elbow, wrist = self.closed.flags(q) if self.closed else (False, False, False)
        turns = {}
        if self.kind == "spherical6r":
            turns = {i: turn_of(float(q[i])) for i in (2, 3, 5)}
        return format_config(shoulder, elbow, wrist, turns)

    # -- solving ----------------------------------------------------------------------------
    def solve(self, pose: np.ndarray, cfg: Config, seed: np.ndarray | None) -> np.ndarray:
        """Joint vector (n,) for a tool pose (4, 4); raises :class:`UnreachableError`."""
        if self.closed is None:
            return self._dls(pose, seed)
        wanted = 0
        best, best_cost, reasons = None, math.inf, []
        for theta, flags in self.closed.branches(pose, cfg):
            if not ((cfg.shoulder is None or flags[0] == cfg.shoulder)
                    and (cfg.elbow is None or flags[1] == cfg.elbow)
                    and (cfg.wrist is None or flags[2] == cfg.wrist)):
                continue
            wanted += 1
            q, why = self._place_in_limits(np.array(theta), cfg, seed)
            if q is None:
                reasons.append(why)
                continue
            cost = float(np.sum((q - seed) ** 2)) if seed is not None else 0.0
            if best is None or cost < best_cost:
                best, best_cost = q, cost
            if seed is None:
                break
        if best is None:
            if not wanted:
                raise UnreachableError(f"no solution with configuration flags {cfg}")
            raise UnreachableError("joint limit: " + "; ".join(dict.fromkeys(reasons)))
        return best

    def _place_in_limits(self, q: np.ndarray, cfg: Config,
                         seed: np.ndarray | None) -> tuple[np.ndarray | None, str]:
        out = [0.0] * len(q)
        q_min, q_max = self._q_min_list, self._q_max_list
        seed_list = None if seed is None else seed.tolist()
        for i, value in enumerate(q.tolist()):
            base = _wrap(value)
            lo, hi = q_min[i], q_max[i]
            if i in cfg.turns:
                v = base + _TWO_PI * cfg.turns[i]
                if not lo - _EPS <= v <= hi + _EPS:
                    return None, (f"{self.names[i]} at {math.degrees(v):.1f}° outside "
                                  f"[{math.degrees(lo):.1f}°, {math.degrees(hi):.1f}°]")
                out[i] = v
                continue
            # every 2π representative inside the limits; choose the one nearest the seed (or 0)
            k_lo = math.ceil((lo - _EPS - base) / _TWO_PI)
            k_hi = math.floor((hi + _EPS - base) / _TWO_PI)
            if k_lo > k_hi:
                return None, (f"{self.names[i]} at {math.degrees(base):.1f}° outside "
                              f"[{math.degrees(lo):.1f}°, {math.degrees(hi):.1f}°]")
            ref = seed_list[i] if seed_list is not None else 0.0
            k = min(max(round((ref - base) / _TWO_PI), k_lo), k_hi)
            out[i] = min(max(base + _TWO_PI * k, lo), hi)
        return np.array(out), ""

    def _dls(self, pose: np.ndarray, seed: np.ndarray | None) -> np.ndarray:
        """Damped least squares on the 6-D pose error, joint limits by clamping."""
        n = len(self.q_min)
        q = np.clip(np.zeros(n) if seed is None else np.array(seed, dtype=float),
                    self.q_min, self.q_max)
        damping = 1e-2
        err_norm = math.inf
        for _ in range(300):
            current = self.fk(q)
            dp = pose[:3, 3] - current[:3, 3]
            r_err = pose[:3, :3] @ current[:3, :3].T
            angle_axis = _log_so3(r_err)
            err = np.concatenate([dp, angle_axis])
            err_norm = float(np.linalg.norm(err))
            if err_norm < 1e-12:
                return q
            jac = self.jacobian(q)
            jjt = jac @ jac.T + damping**2 * np.eye(6)
            q = np.clip(q + jac.T @ np.linalg.solve(jjt, err), self.q_min, self.q_max)
        if err_norm < 1e-9:
            return q
        raise UnreachableError(f"damped least squares did not converge (residual {err_norm:.3g}); "
                               "the pose is out of reach or beyond the joint limits")


def _log_so3(rot: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of a rotation matrix (3, 3)."""
    cos_angle = max(-1.0, min(1.0, (np.trace(rot) - 1.0) / 2.0))
    angle = math.acos(cos_angle)
    w = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    if math.pi - angle < 1e-6:
        # near π: axis from the symmetric part
        sym = (rot + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(sym), 0.0, None))
        k = int(np.argmax(axis))
        axis = sym[k] / axis[k]
        return angle * axis / np.linalg.norm(axis)
    return angle / (2.0 * math.sin(angle)) * w
