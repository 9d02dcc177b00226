"""The arm's true dynamics as plain arrays, for the compiled plant: a serial chain of revolute-Z
joints (the form a standard DH table converts to), its links' spatial inertias, the reflected
rotor inertia and the joint friction.

The controller builds a :class:`SerialChain` from its robot model (Pinocchio) and hands it to the
plant through :meth:`ArmDynamics.serial_chain`; the drives never import the model. The
articulated-body algorithm over it (:func:`vrc.drives.kernel.aba`) gives the same q̈ as
Pinocchio's ``aba`` plus the friction law of ``controller.model.Robot.friction``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from vrc.drives.errors import ConfigurationError


@dataclass(frozen=True)
class SerialChain:
    """n revolute-Z joints, joint i's frame placed in joint i−1's (the base for i = 0).

    ``rot`` (n, 3, 3) and ``pos`` (n, 3) [m]: placement of joint i in its parent at q_i = 0
    (parent-frame axes of the child, child origin in the parent); ``inertia`` (n, 6, 6): spatial
    inertia of the body carried by joint i in its frame, (linear, angular) order [kg, kg·m,
    kg·m²]; ``armature`` (n,) k_r² I_m [kg·m²]; ``gravity`` (3,) [m/s²] in the base frame;
    friction (joint side): ``viscous`` (n,) [N·m·s/rad], Coulomb ``coulomb_mean`` and
    ``coulomb_half`` (n,) [N·m] smoothed by tanh(q̇ / ``smoothing``) (``smoothing`` rad/s):
    τ_f = viscous·q̇ + (mean + half·t)·t, t = tanh(q̇/ε).
    """

    rot: np.ndarray
    pos: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    gravity: np.ndarray
    viscous: np.ndarray
    coulomb_mean: np.ndarray
    coulomb_half: np.ndarray
    smoothing: float

    def __post_init__(self) -> None:
        n = len(self.armature)
        shapes = {"rot": (n, 3, 3), "pos": (n, 3), "inertia": (n, 6, 6), "gravity": (3,),
                  "viscous": (n,), "coulomb_mean": (n,), "coulomb_half": (n,)}
        for name, shape in shapes.items():
            value = np.ascontiguousarray(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise ConfigurationError(f"SerialChain.{name} has shape {value.shape}, "
                                         f"expected {shape}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "armature", np.ascontiguousarray(self.armature, dtype=float))
        if not self.smoothing > 0:
            raise ConfigurationError(f"SerialChain.smoothing must be > 0, got {self.smoothing}")

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.armature)
