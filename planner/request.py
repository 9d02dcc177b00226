"""The planner's own request record (SI units); the controller translates MoveRequests into it.

The planner never imports the interpreter: PDL2 values (mm, degrees, %) are converted by the
controller into these fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from vrc.planner.errors import InvalidMoveError
from vrc.planner.laws import MotionLaw

__all__ = ["Fly", "FlyType", "Interpolation", "Move", "OrientationType", "Override",
           "SpeedOption"]


class Interpolation(Enum):
    """$MOVE_TYPE."""

    JOINT = "joint"
    LINEAR = "linear"
    CIRCULAR = "circular"


class OrientationType(Enum):
    """$ORNT_TYPE: RS_WORLD (single-axis rotation, slerp) or EUL_WORLD (ZYZ angles linear)."""

    RS_WORLD = "rs_world"
    EUL_WORLD = "eul_world"


class SpeedOption(Enum):
    """$SPD_OPT: which speed governs a Cartesian move.

    SPD_LIN: $LIN_SPD (rotation follows); SPD_ROT: $ROT_SPD (translation follows);
    SPD_CONST: the slower of the two, so neither is exceeded.
    """

    SPD_CONST = "spd_const"
    SPD_LIN = "spd_lin"
    SPD_ROT = "spd_rot"


class FlyType(Enum):
    """$FLY_TYPE."""

    FLY_NORM = "fly_norm"  # overlap $FLY_PER % of the deceleration
    FLY_CART = "fly_cart"  # stay within $FLY_DIST of the corner


@dataclass(frozen=True)
class Fly:
    """Fly-by settings of a MOVEFLY: ``percent`` (FLY_NORM, 0–100) or ``distance`` m (FLY_CART)."""

    type: FlyType = FlyType.FLY_NORM
    percent: float = 100.0
    distance: float = 0.01

    def __post_init__(self):
        if not isinstance(self.type, FlyType):
            raise InvalidMoveError(f"unknown fly type {self.type!r}")
        if not (0.0 <= self.percent <= 100.0):
            raise InvalidMoveError(f"$FLY_PER must be within 0..100 %, got {self.percent!r}")
        if not (self.distance >= 0.0) or not math.isfinite(self.distance):
            raise InvalidMoveError(f"$FLY_DIST must be ≥ 0, got {self.distance!r} m")


@dataclass(frozen=True)
class Override:
    """Effective overrides as fractions (product of the PDL2 % variables / 100):
    ``speed`` scales velocities, ``acc``/``dec`` scale accelerations on top of speed²."""

    speed: float = 1.0
    acc: float = 1.0
    dec: float = 1.0

    def __post_init__(self):
        for name in ("speed", "acc", "dec"):
            val = getattr(self, name)
            if not (0.0 < val <= 1.0):
                raise InvalidMoveError(f"{name} override must be within (0, 1], got {val!r}")


@dataclass(frozen=True, eq=False)
class Move:
    """One motion request in SI units.

    Attributes:
        interpolation: JOINT, LINEAR or CIRCULAR.
        target: joint vector (n,) rad, or tool pose (4, 4) in the base frame (m).
        via: CIRCULAR only — the via pose (4, 4) (its position is used).
        law: motion law of the path coordinate.
        lin_spd: $LIN_SPD m/s; rot_spd: $ROT_SPD rad/s; spd_opt: $SPD_OPT.
        lin_acc: m/s², rot_acc: rad/s², lin_jerk: m/s³, rot_jerk: rad/s³ — Cartesian bounds
            (joint limits are always applied on top, slowing the move where needed).
        orientation: $ORNT_TYPE.
        override: effective overrides (fractions).
        cnfg: configuration string for inverse kinematics of a pose target (None: the start's).
        fly: fly-by settings when this is a MOVEFLY (None: stop at the target).
    """

    interpolation: Interpolation
    target: np.ndarray
    via: np.ndarray | None = None
    law: MotionLaw = MotionLaw.TRAPEZOIDAL
    lin_spd: float = 0.5
    rot_spd: float = math.pi / 2.0
    spd_opt: SpeedOption = SpeedOption.SPD_CONST
    lin_acc: float = 4.0
    rot_acc: float = 4.0 * math.pi
    lin_jerk: float = 40.0
    rot_jerk: float = 40.0 * math.pi
    orientation: OrientationType = OrientationType.RS_WORLD
    override: Override = field(default_factory=Override)
    cnfg: str | None = None
    fly: Fly | None = None

    def __post_init__(self):
        for enum, val in ((Interpolation, self.interpolation), (MotionLaw, self.law),
                          (SpeedOption, self.spd_opt), (OrientationType, self.orientation)):
            if not isinstance(val, enum):
                raise InvalidMoveError(f"{enum.__name__} expected, got {val!r}")
        for name in ("lin_spd", "rot_spd", "lin_acc", "rot_acc", "lin_jerk", "rot_jerk"):
            val = getattr(self, name)
            if not (val > 0.0) or not math.isfinite(val):
                raise InvalidMoveError(f"{name} must be positive and finite, got {val!r}")
        target = np.asarray(self.target, dtype=float)
        if not np.all(np.isfinite(target)):
            raise InvalidMoveError("move target contains NaN or infinity")
        object.__setattr__(self, "target", target)
        if self.via is not None:
            via = np.asarray(self.via, dtype=float)
            if via.shape != (4, 4) or not np.all(np.isfinite(via)):
                raise InvalidMoveError("the via point must be a finite (4, 4) pose")
            object.__setattr__(self, "via", via)
        if self.interpolation is Interpolation.CIRCULAR and self.via is None:
            raise InvalidMoveError("a CIRCULAR move needs a VIA point")
        if self.interpolation is not Interpolation.JOINT and target.shape != (4, 4):
            raise InvalidMoveError("a Cartesian move needs a (4, 4) pose target, "
                                   f"got shape {target.shape}")
