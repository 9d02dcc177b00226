"""Seed 000's model-based control of a parallel manipulator (``--control parallel``, the five-bar).

Eliminating the loop-closure multipliers λ, the n + m equations of motion of the closed chain are

    M q̈ + B(q, q̇) = A(q) τ,   A = P S,  B = P b + Ψᵀ (Ψ M⁻¹ Ψᵀ)⁻¹ Ψ̇ q̇,
    P = I − Ψᵀ (Ψ M⁻¹ Ψᵀ)⁻¹ Ψ M⁻¹

(S selects the actuated joints, b = C q̇ + g + friction). The seed's partitioning
A τ = α τ' + β with α = M(q), β = B(q, q̇) gives τ = A⁺ (M τ' + B) with the pseudo-inverse of the
rank-deficient A (4 × 2), and q̈ = τ'. τ' is PD on the actuated joints,
τ'_θ = θ̈_d + K_v (θ̇_d − θ̇) + K_p (θ_d − θ), completed for the passive joints by the
loop-closure (Ψ τ' = −Ψ̇ q̇), so that the actuated motion never fights the constraint. The passive
joints and their rates are **estimated** from the measured actuated ones by direct kinematics
(``FiveBar.estimate``), never read from the plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from vrc.controller.servo.laws import (
    ControlLaw,
    JointFeedback,
    JointReference,
    ServoCommand,
    ServoLaw,
    SetpointKind,
    _gain,
)

__all__ = ["ParallelLaw", "partitioned_terms"]


def partitioned_terms(model: object, q: np.ndarray, qd: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(M (4, 4), A (4, 2), B (4,), Ψ (2, 4)) of the seed's M q̈ + B = A τ at (q, q̇)."""
    from vrc.controller.model.fivebar import ACTUATED

    m = model.full_mass_matrix(q)
    b = model.full_bias(q, qd)
    _, ps, drift = model.loop_terms(q, qd)
    minv_pt = model.full_mass_inverse(q) @ ps.T
    g_inv = _inv2(ps @ minv_pt)
    proj = np.eye(4) - ps.T @ g_inv @ minv_pt.T  # P = I − Ψᵀ G⁻¹ Ψ M⁻¹ (M symmetric)
    big_b = proj @ b + ps.T @ g_inv @ drift
    return m, proj[:, list(ACTUATED)], big_b, ps  # A = P S: S picks the actuated columns


def _inv2(g: np.ndarray) -> np.ndarray:
    """The inverse of a 2 × 2 matrix in closed form."""
    det = g[0, 0] * g[1, 1] - g[0, 1] * g[1, 0]
    return np.array([[g[1, 1], -g[0, 1]], [-g[1, 0], g[0, 0]]]) / det


class ParallelLaw(ServoLaw):
    """The partitioned law on a :class:`~controller.model.fivebar.FiveBar` ``model`` with
    K_p (2,) 1/s², K_v (2,) 1/s (default: the robot's ``ct_kp``, ``ct_kd``)."""

    law = ControlLaw.PARALLEL

    def __init__(self, model: object, kp: np.ndarray | None = None,
                 kv: np.ndarray | None = None) -> None:
        super().__init__(model.dof)
        self.model = model
        self.kp = _gain(model.gains.ct_kp if kp is None else kp, 2, "kp")
        self.kv = _gain(model.gains.ct_kd if kv is None else kv, 2, "kv")
        self.q_est = np.zeros(4)  # the last estimate of the full joint vector (θ1, φ1, θ2, φ2)
        self.qd_est = np.zeros(4)
        self.cycles = 0
        self.min_type1 = np.inf  # smallest |det| of each singularity measure seen (m²)
        self.min_type2 = np.inf

    @property
    def report(self) -> ParallelReport:
        """Counters of the run so far."""
        return ParallelReport(self.cycles, self.min_type1, self.min_type2)

    def update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        from vrc.controller.model.fivebar import ACTUATED, PASSIVE

        m = self.model
        q, qd = m.estimate(fb.q, fb.qd)
        self.q_est, self.qd_est = q, qd
        mass, a, b, ps = partitioned_terms(m, q, qd)
        tp = np.empty(4)
        act, pas = list(ACTUATED), list(PASSIVE)
        tp[act] = ref.qdd + self.kv * (ref.qd - fb.qd) + self.kp * (ref.q - fb.q)
        # passive part from the loop closure: K τ'_θ + K* τ'_φ = −Ψ̇ q̇
        tp[pas] = -_inv2(ps[:, pas]) @ (ps[:, act] @ tp[act] + m.psi_dot_qd(q, qd))
        # A⁺ = (AᵀA)⁻¹ Aᵀ: A (4 × 2) has full column rank away from singularities
        tau = _inv2(a.T @ a) @ (a.T @ (mass @ tp + b))
        t1, t2 = m.singularity(q)
        self.cycles += 1
        self.min_type1 = min(self.min_type1, abs(t1))
        self.min_type2 = min(self.min_type2, abs(t2))
        return ServoCommand(SetpointKind.TORQUE, ref.q, self._zeros, tau)


@dataclass(frozen=True)
class ParallelReport:
    """``cycles`` run, the smallest |type 1| and |type 2| singularity measures seen (m²)."""

    cycles: int
    min_type1: float
    min_type2: float

    def describe(self) -> str:
        return (f"parallel: passive joints estimated by direct kinematics in {self.cycles} "
                f"cycles; closest to a singularity: type 1 |det| {self.min_type1:.4f}, type 2 "
                f"|det K*| {self.min_type2:.4f} m^2")
