"""Penalty contact of the tool with a work cell surface: the world's side of the hybrid law.

The plant asks :meth:`PenaltyContact.generalized_force` once per integration step (it satisfies
``drives.plant.ExternalForce``). With the tool point p at signed distance d(p) < 0 (inside the
material) the surface pushes back along its normal n with

    f_n = max(k·(−d) − c·(v·n), 0)          (N; penalty spring and damper, never pulling)
    f_t = −μ f_n v_t / √(|v_t|² + ε²)        (N; Coulomb sliding friction, smoothed at v_t → 0)

k, c, μ from the cell file; the generalised force is J_v(q)ᵀ (f_n n + f_t). The last step's
force is the force sensor's reading (:attr:`force`, :attr:`normal_force`): an ideal sensor at
the tool, read by the controller at the SYNC like the encoders.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PenaltyContact"]

#: m/s: sliding speed over which Coulomb friction is smoothed (keeps the plant's ODE integrable)
FRICTION_SMOOTHING = 1e-3


class PenaltyContact:
    """Contact of ``robot``'s tool point with ``surface`` (a :class:`controller.cell.Surface`).

    ``robot`` is the plant's (true) model: ``fk`` and ``jacobian``.
    """

    def __init__(self, robot: object, surface: object) -> None:
        self.robot = robot
        self.surface = surface
        self.force = np.zeros(3)
        self.normal_force = 0.0
        self.penetration = 0.0
        self._zero = np.zeros(robot.dof)

    def generalized_force(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """J_vᵀ f (n,) N·m at joints q (n,) rad, q̇ (n,) rad/s; records the sensor reading."""
        s = self.surface
        p = self.robot.fk(q)[:3, 3]
        d = s.distance(p)
        if d >= 0.0:
            self.force = np.zeros(3)
            self.normal_force = self.penetration = 0.0
            return self._zero
        jac = self.robot.jacobian(q)[:3]
        v = jac @ qd
        n = s.normal_at(p)
        vn = float(v @ n)
        fn = max(s.stiffness * (-d) - s.damping * vn, 0.0)
        vt = v - vn * n
        speed = math.sqrt(float(vt @ vt) + FRICTION_SMOOTHING**2)
        f = fn * n - (s.friction * fn / speed) * vt
        self.force, self.normal_force, self.penetration = f, fn, -d
        return jac.T @ f


class CellContact:
    """Every surface of a work cell in contact with the tool (a sum of :class:`PenaltyContact`);
    the force sensor reads the cell's ``[contact]`` surface (else the first surface)."""

    def __init__(self, robot: object, cell: object) -> None:
        self.parts = [PenaltyContact(robot, s) for s in cell.surfaces]
        sensed = cell.contact_surface
        self.sensed = next((p for p in self.parts if p.surface is sensed), self.parts[0])
        self._zero = np.zeros(robot.dof)

    @property
    def normal_force(self) -> float:
        """N: the sensed surface's normal force at the last step."""
        return self.sensed.normal_force

    @property
    def force(self) -> np.ndarray:
        """(3,) N: the sensed surface's contact force at the last step (base axes)."""
        return self.sensed.force

    def generalized_force(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Σ J_vᵀ f (n,) N·m over the surfaces."""
        total = self._zero
        for part in self.parts:
            total = total + part.generalized_force(q, qd)
        return total
