"""Seed 000's constrained motion with a commanded normal force (``--control hybrid``).

**Planar arm on a curve** (:class:`ConstrainedCurveLaw`, the seed's 2R on f(x, y) = 0): the curve
is parametrised by φ (circle: c(φ) = c₀ + r (cos φ, sin φ), the seed's four-bar analogy; line:
c(φ) = p₀ + φ u), Θ = h(φ) with J_h = ∂h/∂φ = J⁻¹ c'(φ) and h'' = J⁻¹ (c'' − J̇(Θ, J_h) J_h), and

    τ = λ(t) ∇F(Θ) + τ_φ,   τ_φ = M(Θ) (J_h τ'_φ + h'' φ̇²) + C(Θ, Θ̇) Θ̇ + G(Θ),
    τ'_φ = φ̈_d + K_v (φ̇_d − φ̇) + K_p (φ_d − φ)

— the seed's [α]_φ = M J_h, β_φ = C + M J̇_h φ̇ + G — plus a damping of the normal speed,
M J⁻¹ (−k_vn (v·n) n), for the compliant surface (zero while the tip slides on the curve).
F(Θ) = −d(K(Θ)) is the depth into the material (d the cell surface's signed distance), so
∇F = −J_vᵀ n and λ > 0 presses. The model terms are evaluated at the measured Θ (which is h(φ)
up to the contact's penetration λ/k); φ, φ̇ are the tip's projection on the curve, from direct
kinematics. The desired φ_d(t) is the projection of the joint reference's Cartesian image, so
any MOVE along the curve serves.

**6-axis arm on a surface** (:class:`HybridForceMotionLaw`, hybrid position/force): in the
surface frame at the tool point (normal n, the selection of the force direction; the tool frame
when its z axis is along n) the operational-space law of :mod:`.cartesian` controls the motion in
the tangent plane and the orientation, the normal direction gets the force
f = −(λ + k_i ∫ (λ − f_n,measured) dt) n plus a damping of the normal speed, and the cell's
friction coefficient feeds μ λ forward along the desired sliding direction.

Both laws add k_i ∫ (λ − f_n,measured) dt to λ when a force sensor is attached (:attr:`sensor`,
the plant contact's reading): with an exact model the seed's open-loop λ∇F already gives the
force, the integral takes up what model errors (masses × 1.2 lift the tip off the curve) and
joint friction at rest hold back.

λ(t) is the cell file's ``[contact]`` force (the PDL2 subset has no force statement, so the
command lives in the cell), timed from the moment the reference reaches the surface: while the
reference's tool point is more than :data:`ENGAGE` off the surface (a program's approach and
retreat moves) the arm is position-controlled by the Cartesian law instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from vrc.controller.servo.cartesian import CartesianLaw, damped_inverse, pose_error
from vrc.controller.servo.errors import ServoError
from vrc.controller.servo.laws import (
    ControlLaw,
    JointFeedback,
    JointReference,
    ServoCommand,
    ServoLaw,
    SetpointKind,
)

__all__ = ["ENGAGE", "ConstrainedCurveLaw", "HybridForceMotionLaw", "make_hybrid_law"]

#: m: the force law acts while the reference's tool point is within this of the surface (or in
#: it); farther away the arm is position-controlled (approach and retreat moves of a program)
ENGAGE = 0.002


@dataclass(frozen=True)
class _HybridReport:
    """Normal-force tracking |λ − f_n| (N) over ``cycles`` cycles."""

    cycles: int
    max_error: float
    rms_error: float

    def describe(self) -> str:
        return (f"hybrid: force error max {self.max_error:.2f} N, rms {self.rms_error:.2f} N "
                f"over {self.cycles} cycles")


class _ForceClock:
    """λ(t) from the cell's profile, t counted in law updates of ``dt`` s from ``t0``."""

    def __init__(self, command: object, dt: float = 0.001) -> None:
        self.command = command
        self.dt = dt
        self.t0 = 0.0
        self.k = 0

    def reset(self, t0: float, dt: float) -> None:
        self.t0, self.dt, self.k = float(t0), float(dt), 0

    def tick(self) -> float:
        t = self.t0 + self.k * self.dt
        self.k += 1
        return self.command.at(t)


class _HybridBase(ServoLaw):
    law = ControlLaw.HYBRID

    def __init__(self, model: object, spec: object, surface: object, command: object) -> None:
        super().__init__(model.dof)
        self.model = model
        self.spec = spec
        self.surface = surface
        self.clock = _ForceClock(command)
        self._armature = np.asarray(getattr(model, "armature", np.zeros(self.dof)), float)
        #: the force sensor (an object with ``normal_force``, N), None: open-loop λ
        self.sensor: object | None = None
        self.lam = 0.0  # this cycle's commanded normal force, N
        self.integral = 0.0  # ∫ (λ − f_n) dt, N·s
        self.dt = 0.001
        self.cycles = 0
        self.sq_sum = 0.0
        self.max_force_error = 0.0
        # Away from the surface the arm is position-controlled (the Cartesian law); the force
        # law takes over while the reference's tool point is on the surface (within ENGAGE).
        self.free = CartesianLaw(model, spec)
        self.engaged = False

    def _free_motion(self, ref: JointReference, fb: JointFeedback) -> ServoCommand | None:
        """The Cartesian law's command while the reference is off the surface, else None
        (and on engaging: λ(t) restarts at its first row, the force integral at zero)."""
        d_ref = self.surface.distance(self.model.fk(ref.q)[:3, 3])
        if d_ref > ENGAGE:
            self.engaged = False
            self.lam = 0.0
            self.tau_normal = self._zeros
            cmd = self.free.update(ref, fb)
            self.tau_motion = cmd.torque
            return cmd
        if not self.engaged:
            self.engaged = True
            self.clock.k = 0
            self.integral = 0.0
        return None
        self.tau_normal = np.zeros(self.dof)  # this cycle's λ∇F part, N·m
        self.tau_motion = np.zeros(self.dof)  # this cycle's motion part, N·m

    def reset_clock(self, t0: float, dt: float) -> None:
        """Time λ(t) from ``t0`` s (the reference's sample lead) in steps of ``dt`` s."""
        self.clock.reset(t0, dt)
        self.integral = 0.0
        self.dt = dt

    def _push(self) -> float:
        """This cycle's λ(t) (kept in :attr:`lam`) and the force to apply, N: λ plus k_i times
        the integral of λ − f_n,measured when a force sensor is attached (it takes up what the
        model's errors and the joints' friction hold back; without a sensor, open-loop λ)."""
        self.lam = lam = self.clock.tick()
        if self.sensor is not None and self.sensor.normal_force > 0.0:
            # in contact (out of contact there is nothing to track and the integral would
            # only wind up before the touch-down)
            err = lam - float(self.sensor.normal_force)
            self.cycles += 1
            if self.cycles > 50:  # past the first contact transient
                self.sq_sum += err * err
                self.max_force_error = max(self.max_force_error, abs(err))
            if self.spec.force_ki > 0.0:
                self.integral += err * self.dt
        return lam + self.spec.force_ki * self.integral

    @property
    def report(self) -> _HybridReport:
        """Force tracking so far (sensor attached, in contact), after the first 50 cycles."""
        k = max(self.cycles - 50, 0)
        return _HybridReport(k, self.max_force_error, math.sqrt(self.sq_sum / k) if k else 0.0)

    def _rigid(self, fb: JointFeedback, qdd: np.ndarray) -> np.ndarray:
        return self.model.rnea(fb.q, fb.qd, qdd) + self._armature * qdd


class ConstrainedCurveLaw(_HybridBase):
    """The seed's constrained 2R law on a circle or line ``surface`` with λ(t) from
    ``command``; K_p, K_v (1/s², 1/s) of φ are the first entries of the Cartesian gains."""

    def __init__(self, model: object, spec: object, surface: object, command: object) -> None:
        super().__init__(model, spec, surface, command)
        from vrc.controller.cell import SurfaceKind

        if surface.kind is SurfaceKind.PLANE:
            raise ServoError("the constrained planar law needs a circle or line surface")
        self.circle = surface.kind is SurfaceKind.CIRCLE
        self.kp, self.kv = float(spec.kp[0]), float(spec.kv[0])
        if not self.circle:
            n = surface.normal
            self.u = np.array([n[1], -n[0], 0.0])  # the line's direction
        self.phi = 0.0  # measured φ, last cycle
        self.phi_d = 0.0

    # -- the curve --------------------------------------------------------------------------
    def curve(self, phi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """c(φ), c'(φ), c''(φ), each (3,) m (per rad, per rad²; per m for a line)."""
        s = self.surface
        if self.circle:
            cs, sn = math.cos(phi), math.sin(phi)
            r = s.radius
            return (s.center + r * np.array([cs, sn, 0.0]), r * np.array([-sn, cs, 0.0]),
                    r * np.array([-cs, -sn, 0.0]))
        return s.point + phi * self.u, self.u.copy(), np.zeros(3)

    def phase(self, p: np.ndarray, v: np.ndarray, a: np.ndarray | None = None
              ) -> tuple[float, float, float]:
        """φ, φ̇, φ̈ of a point p (3,) m moving with v (3,) m/s, a (3,) m/s² (its projection)."""
        if not self.circle:
            rel = p - self.surface.point
            return float(rel @ self.u), float(v @ self.u), 0.0 if a is None else float(a @ self.u)
        x, y = p[0] - self.surface.center[0], p[1] - self.surface.center[1]
        rho2 = x * x + y * y
        phi = math.atan2(y, x)
        phid = (x * v[1] - y * v[0]) / rho2
        if a is None:
            return phi, phid, 0.0
        phidd = (x * a[1] - y * a[0]) / rho2 - 2.0 * phid * (x * v[0] + y * v[1]) / rho2
        return phi, phid, phidd

    def update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        free = self._free_motion(ref, fb)
        if free is not None:
            return free
        m = self.model
        j_d = m.jacobian(ref.q)
        phi_d, phid_d, phidd_d = self.phase(m.fk(ref.q)[:3, 3], (j_d @ ref.qd)[:3],
                                            (j_d @ ref.qdd + m.jdot_qd(ref.q, ref.qd))[:3])
        jac = m.jacobian(fb.q)
        p = m.fk(fb.q)[:3, 3]
        phi, phid, _ = self.phase(p, (jac @ fb.qd)[:3])
        if self.circle:  # the branch of atan2 nearest the desired φ
            phi += 2.0 * math.pi * round((phi_d - phi) / (2.0 * math.pi))
        self.phi, self.phi_d = phi, phi_d
        tau_prime = phidd_d + self.kv * (phid_d - phid) + self.kp * (phi_d - phi)
        _, c1, c2 = self.curve(phi)
        jp = jac[:2]
        h1 = np.linalg.solve(jp, c1[:2])  # J_h
        h2 = np.linalg.solve(jp, c2[:2] - m.jdot_qd(fb.q, h1)[:2])  # h''
        qdd = h1 * tau_prime + h2 * phid * phid
        # The seed leaves the normal motion to the constraint; on a compliant surface a damping
        # of the normal speed keeps the touch-down from bouncing (zero while sliding on it).
        n = self.surface.normal_at(p)
        v_n = float((jac[:3] @ fb.qd) @ n)
        qdd = qdd + np.linalg.solve(jp, -self.spec.force_kv * v_n * n[:2])
        tau_phi = self._rigid(fb, qdd)
        # friction at the joint velocity of the reference motion along the curve
        tau_phi = tau_phi + m.friction(h1 * (phid_d + (self.kp / self.kv) * (phi_d - phi)))
        tau_n = -self._push() * (jac[:3].T @ n)  # λ ∇F
        self.tau_normal, self.tau_motion = tau_n, tau_phi
        return ServoCommand(SetpointKind.TORQUE, ref.q, self._zeros, tau_phi + tau_n)


class HybridForceMotionLaw(_HybridBase):
    """Hybrid position/force control of a 6-axis arm on ``surface`` (any kind) with λ(t)."""

    def __init__(self, model: object, spec: object, surface: object, command: object) -> None:
        super().__init__(model, spec, surface, command)
        if tuple(spec.task) != tuple(range(6)):
            raise ServoError("the hybrid law on a 6-axis arm needs all six task rows")
        self.kp = np.asarray(spec.kp, float)
        self.kv = np.asarray(spec.kv, float)
        self.tangent_error = 0.0  # |P e_p|, m, last cycle

    def update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        free = self._free_motion(ref, fb)
        if free is not None:
            return free
        m, spec = self.model, self.spec
        j_d = m.jacobian(ref.q)
        xd_dot = j_d @ ref.qd
        xd_ddot = j_d @ ref.qdd + m.jdot_qd(ref.q, ref.qd)
        jac = m.jacobian(fb.q)
        pose = m.fk(fb.q)
        e = pose_error(m.fk(ref.q), pose)
        v = jac @ fb.qd
        n = self.surface.normal_at(pose[:3, 3])
        proj = np.eye(3) - np.outer(n, n)  # selection: motion in the tangent plane
        a_star = xd_ddot + self.kv * (xd_dot - v) + self.kp * e
        a_star[:3] = proj @ a_star[:3] - spec.force_kv * float(v[:3] @ n) * n
        self.tangent_error = float(np.linalg.norm(proj @ e[:3]))
        jinv, _, _ = damped_inverse(jac, spec.singular_sigma, spec.damping_max)
        qdd = jinv @ (a_star - m.jdot_qd(fb.q, fb.qd))
        tau_motion = self._rigid(fb, qdd) + m.friction(jinv @ (xd_dot + (self.kp / self.kv) * e))
        push = self._push()
        lam = self.lam
        # sliding friction μ λ fed forward along the desired tangential velocity
        vt = proj @ xd_dot[:3]
        slide = vt / math.sqrt(float(vt @ vt) + 1e-6)
        tau_n = jac[:3].T @ (-push * n)
        tau_motion = tau_motion + jac[:3].T @ (self.surface.friction * lam * slide)
        self.tau_normal, self.tau_motion = tau_n, tau_motion
        return ServoCommand(SetpointKind.TORQUE, ref.q, self._zeros, tau_motion + tau_n)


def make_hybrid_law(model: object, spec: object, cell: object) -> ServoLaw:
    """The seed's constrained law for a 2-joint arm, hybrid position/force for a 6-axis arm."""
    surface = cell.contact_surface
    if model.dof == 2:
        return ConstrainedCurveLaw(model, spec, surface, cell.contact)
    return HybridForceMotionLaw(model, spec, surface, cell.contact)
