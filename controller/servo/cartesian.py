"""Seed 000's Cartesian model-based control (operational-space law, Khatib).

    F = M_x(q) (ẍ_d + K_v ė + K_p e) + C_x(q, q̇) + G_x(q),   τ = Jᵀ(q) F (+ τ_r)

with M_x = J⁻ᵀ M J⁻¹, C_x = J⁻ᵀ (C q̇ − M J⁻¹ J̇ q̇), G_x = J⁻ᵀ g. Substituting,
τ = M J⁻¹ (a* − J̇ q̇) + C q̇ + g = RNEA(q, q̇, J⁻¹ (a* − J̇ q̇)), which is how it is evaluated
(one Pinocchio RNEA call; :func:`operational_space_terms` gives the seed's M_x, C_x, G_x for
the tests). X and Ẋ come from direct kinematics and the Jacobian at the measured q, q̇ — no
inverse kinematics in the loop. The task rows (``CartesianSpec.task``) pick the components of
[p; φ]: p the tool point, φ the orientation error as a rotation vector on SO(3),

    e_o = log(R_d Rᵀ)   (base axes; ė_o ≈ ω_d − ω, exact to first order in |e_o|),

not a difference of Euler angles. The desired motion is the Cartesian image of the joint
reference: X_d = K(q_d), Ẋ_d = J(q_d) q̇_d, Ẍ_d = J(q_d) q̈_d + J̇ q̇_d — a MOVE LINEAR's joint
reference images the planned line, a MOVE JOINT its own (curved) Cartesian path.

Near a singularity J⁻¹ becomes the damped inverse Jᵀ(J Jᵀ + λ² I)⁻¹ with the variable damping
λ² = (1 − (σ_min/σ₀)²) λ_max² for σ_min < σ₀ (Nakamura, Chiaverini); the law counts those cycles
and the smallest σ seen (:attr:`CartesianLaw.report`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from vrc.controller.servo.laws import (
    ControlLaw,
    FrictionCompensation,
    JointFeedback,
    JointReference,
    ServoCommand,
    ServoLaw,
    SetpointKind,
)

__all__ = ["CartesianLaw", "CartesianReport", "damped_inverse", "operational_space_terms",
           "pose_error"]


def damped_inverse(jac: np.ndarray, sigma0: float, lam_max: float
                   ) -> tuple[np.ndarray, float, bool]:
    """(J# (n, m), σ_min, damped) of ``jac`` (m, n): the pseudo-inverse, damped with the
    variable factor λ² = (1 − (σ_min/σ₀)²) λ_max² when σ_min < ``sigma0``.

    For a square J the plain inverse comes first: 1/‖J⁻¹‖_F ≤ σ_min ≤ √m/‖J⁻¹‖_F, so when the
    lower bound clears σ₀ the inverse is the answer and the (costlier) SVD is skipped; σ_min is
    then reported as that lower bound."""
    m, n = jac.shape
    if m == n:
        try:
            inv = np.linalg.inv(jac)
        except np.linalg.LinAlgError:
            inv = None
        if inv is not None:
            bound = 1.0 / math.sqrt(float(np.sum(inv * inv)))
            if bound >= sigma0:
                return inv, bound, False
    u, s, vt = np.linalg.svd(jac, full_matrices=False)
    sigma = float(s[-1])
    if sigma >= sigma0:
        return (vt.T / s) @ u.T, sigma, False
    lam2 = (1.0 - (sigma / sigma0) ** 2) * lam_max**2
    return (vt.T * (s / (s * s + lam2))) @ u.T, sigma, True


def pose_error(t_des: np.ndarray, t_act: np.ndarray) -> np.ndarray:
    """(6,) [p_d − p; log(R_d Rᵀ)] of desired and actual poses (4, 4): m, rad (base axes)."""
    e = np.empty(6)
    e[:3] = t_des[:3, 3] - t_act[:3, 3]
    e[3:] = pin.log3(t_des[:3, :3] @ t_act[:3, :3].T)
    return e


def operational_space_terms(model: object, q: np.ndarray, qd: np.ndarray, rows: tuple[int, ...]
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The seed's M_x (m, m), C_x (m,), G_x (m,) of the task ``rows`` at (q, q̇) (square,
    non-singular J only): M_x = J⁻ᵀ M J⁻¹, C_x = J⁻ᵀ (C q̇ − M J⁻¹ J̇ q̇), G_x = J⁻ᵀ g."""
    jac = model.jacobian(q)[list(rows)]
    jinv = np.linalg.inv(jac)
    m = model.mass_matrix(q)
    cqd = model.rnea(q, qd, np.zeros_like(q)) - model.gravity(q)
    jdqd = model.jdot_qd(q, qd)[list(rows)]
    return jinv.T @ m @ jinv, jinv.T @ (cqd - m @ jinv @ jdqd), jinv.T @ model.gravity(q)


@dataclass(frozen=True)
class CartesianReport:
    """Summary of a Cartesian law's run: ``cycles``, ``damped_cycles`` (damped inverse in use),
    ``min_sigma`` (smallest singular value of the task Jacobian), ``min_clearance`` m (None
    without obstacles) and the ``nearest`` obstacle."""

    cycles: int
    damped_cycles: int
    min_sigma: float
    min_clearance: float | None
    nearest: str | None

    def describe(self) -> str:
        """One line for summaries."""
        text = (f"cartesian: {self.cycles} cycles, damped inverse in {self.damped_cycles} "
                f"(min sigma {self.min_sigma:.4f})")
        if self.min_clearance is not None:
            text += f", min clearance {self.min_clearance * 1e3:.1f} mm to {self.nearest}"
        return text


class CartesianLaw(ServoLaw):
    """The operational-space law on ``model`` (a :class:`controller.model.Robot`, possibly with
    perturbed masses) with ``spec`` (:class:`CartesianSpec`: task rows, K_p 1/s², K_v 1/s,
    damping) and an optional :class:`ObstacleRepulsion`. Friction is compensated at the joint
    velocity J# (ẋ_d + (K_p/K_v) e) (:class:`FrictionCompensation` REFERENCE, mapped through
    the inverse Jacobian), or not at all with ``friction=NONE`` (the seed's law exactly)."""

    law = ControlLaw.CARTESIAN

    def __init__(self, model: object, spec: object, repulsion: object | None = None,
                 friction: FrictionCompensation = FrictionCompensation.REFERENCE) -> None:
        super().__init__(model.dof)
        self.model = model
        self.spec = spec
        self.rows = list(spec.task)
        self.kp = np.asarray(spec.kp, float)
        self.kv = np.asarray(spec.kv, float)
        self.rate = self.kp / self.kv
        self.repulsion = repulsion
        self.friction = FrictionCompensation(friction)
        self._armature = np.asarray(getattr(model, "armature", np.zeros(self.dof)), float)
        self.cycles = 0
        self.damped_cycles = 0
        self.min_sigma = math.inf
        self.min_clearance: float | None = None
        self.nearest: str | None = None
        self.last_error = np.zeros(len(self.rows))

    # -- the law --------------------------------------------------------------------------
    def task_acceleration(self, ref: JointReference, fb: JointFeedback, jac: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a* − J̇q̇ (m,), e (m,), ẋ_d (m,)) for the task rows, ``jac`` (6, n) the Jacobian at
        fb.q: the commanded task acceleration minus the drift, the pose error, the desired
        task velocity."""
        m, rows = self.model, self.rows
        j_d = m.jacobian(ref.q)
        xd_dot = j_d @ ref.qd
        xd_ddot = j_d @ ref.qdd + m.jdot_qd(ref.q, ref.qd)
        e = pose_error(m.fk(ref.q), m.fk(fb.q))[rows]
        e_dot = (xd_dot - jac @ fb.qd)[rows]
        a_star = xd_ddot[rows] + self.kv * e_dot + self.kp * e
        return a_star - m.jdot_qd(fb.q, fb.qd)[rows], e, xd_dot[rows]

    def update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        m = self.model
        full = m.jacobian(fb.q)
        rhs, e, xd_dot = self.task_acceleration(ref, fb, full)
        jac = full[self.rows]
        jinv, sigma, damped = damped_inverse(jac, self.spec.singular_sigma, self.spec.damping_max)
        qdd = jinv @ rhs
        tau = self._dynamics(fb, qdd)
        if self.friction is FrictionCompensation.REFERENCE:
            tau = tau + m.friction(jinv @ (xd_dot + self.rate * e))
        elif self.friction is FrictionCompensation.DESIRED:
            tau = tau + m.friction(ref.qd)
        elif self.friction is FrictionCompensation.MEASURED:
            tau = tau + m.friction(fb.qd)
        if self.repulsion is not None:
            tau = tau + self.repulsion.torque(fb.q)
            self._note_clearance()
        self.cycles += 1
        self.damped_cycles += damped
        self.min_sigma = min(self.min_sigma, sigma)
        self.last_error = e
        return ServoCommand(SetpointKind.TORQUE, ref.q, self._zeros, tau)

    def _dynamics(self, fb: JointFeedback, qdd: np.ndarray) -> np.ndarray:
        """M q̈ + C q̇ + g (n,) without friction (the seed's Jᵀ(M_x a* + C_x + G_x))."""
        m = self.model
        if hasattr(m, "rnea"):
            return m.rnea(fb.q, fb.qd, qdd) + self._armature * qdd
        return m.inverse_dynamics(fb.q, fb.qd, qdd) - m.friction(fb.qd)

    def _note_clearance(self) -> None:
        c = self.repulsion.last
        if c is not None and (self.min_clearance is None or c.distance < self.min_clearance):
            self.min_clearance, self.nearest = c.distance, c.obstacle

    @property
    def report(self) -> CartesianReport:
        """Counters of the run so far."""
        return CartesianReport(self.cycles, self.damped_cycles, self.min_sigma,
                               self.min_clearance, self.nearest)
