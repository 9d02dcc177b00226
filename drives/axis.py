"""Per-joint drive parameters (motor, gear, encoder, loop gains) and bus-unit scaling.

Bus units (API.md §4): position in encoder increments on the motor side, velocity in
increments/s, torque in per mille of the rated motor torque 0x6076. :class:`Scaling` holds the
vectorized conversions so master and drives agree bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from vrc.drives.errors import ConfigurationError

I32_MAX = 2**31 - 1


@dataclass(frozen=True)
class AxisParams:
    """One joint's drive: motor + gear + encoder + loop gains (all motor side unless noted).

    gear_ratio: motor revolutions per joint revolution (−).
    encoder_counts: increments per motor revolution.
    rated_torque, peak_torque: motor N·m (0x6076 = rated in mN·m; 0x6072 default = peak).
    pos_kp: position loop gain [1/s]; vel_kp [N·m·s/rad]; vel_ki [1/s] (PI: kp·(e + ki∫e)).
    q_min, q_max: joint rad (software position limits 0x607D).
    max_motor_speed: motor rad/s (0x6080, in rpm); torque_time_constant: torque loop lag [s].
    following_error_window: joint rad (0x6065); following_error_timeout_ms: 0x6066.
    quick_stop_decel: motor rad/s² of the quick-stop / fault-reaction ramp (0x6085);
    None = max_motor_speed / 0.05 s.
    """

    gear_ratio: float
    encoder_counts: int
    rated_torque: float
    peak_torque: float
    pos_kp: float
    vel_kp: float
    vel_ki: float
    q_min: float = -math.pi
    q_max: float = math.pi
    max_motor_speed: float = 300.0
    torque_time_constant: float = 2e-4
    following_error_window: float = 0.1
    following_error_timeout_ms: int = 10
    quick_stop_decel: float | None = None

    def __post_init__(self) -> None:
        # Coerce NumPy scalars (robot arrays) to Python numbers: scalar float math on
        # np.float64 is several times slower in the inner loops.
        for name, kind in self.__annotations__.items():
            value = getattr(self, name)
            if value is None:
                continue
            cast = int if kind == "int" else float
            try:
                object.__setattr__(self, name, cast(value))
            except (TypeError, ValueError):
                msg = f"AxisParams.{name} must be a number, got {value!r}"
                raise ConfigurationError(msg) from None
        positive = ("gear_ratio", "encoder_counts", "rated_torque", "peak_torque")
        for name in positive:
            if not getattr(self, name) > 0:
                msg = f"AxisParams.{name} must be positive, got {getattr(self, name)}"
                raise ConfigurationError(msg)
        for name in ("pos_kp", "vel_kp", "vel_ki", "torque_time_constant", "max_motor_speed"):
            if not getattr(self, name) >= 0:
                msg = f"AxisParams.{name} must be ≥ 0, got {getattr(self, name)}"
                raise ConfigurationError(msg)
        if not self.q_min < self.q_max:
            raise ConfigurationError(f"AxisParams q_min {self.q_min} must be < q_max {self.q_max}")
        reach = max(abs(self.q_min), abs(self.q_max)) * self.counts_per_rad
        if reach > I32_MAX:
            raise ConfigurationError(
                f"joint range ±{max(abs(self.q_min), abs(self.q_max)):.3f} rad = {reach:.3g} "
                "increments overflows INTEGER32 (lower encoder_counts or gear_ratio)"
            )
        if self.peak_torque / self.rated_torque * 1000 > 65535:
            raise ConfigurationError("peak_torque / rated_torque exceeds the ‰ range of 0x6072")

    @property
    def counts_per_rad(self) -> float:
        """Increments per joint radian (gear · cpr / 2π)."""
        return self.gear_ratio * self.encoder_counts / (2 * math.pi)

    @property
    def decel(self) -> float:
        """Quick-stop deceleration, motor rad/s²."""
        if self.quick_stop_decel is not None:
            return self.quick_stop_decel
        return max(self.max_motor_speed, 1.0) / 0.05

    def gear_fraction(self) -> Fraction:
        """0x6091 as motor revs / shaft revs (a rational approximation of ``gear_ratio``)."""
        return Fraction(self.gear_ratio).limit_denominator(10000)


class Scaling:
    """Vectorized conversions between joint SI values (n,) and bus units (n,) int64."""

    def __init__(self, params: Sequence[AxisParams]) -> None:
        self.n = len(params)
        self.counts_per_rad = np.array([p.counts_per_rad for p in params])
        self.gear = np.array([p.gear_ratio for p in params])
        self.rated = np.array([p.rated_torque for p in params])
        # joint N·m per ‰ of rated motor torque
        self.nm_per_permille = self.rated * self.gear / 1000.0

    def to_counts(self, q: np.ndarray) -> np.ndarray:
        """Joint rad (n,) → position increments (n,) int64."""
        return np.rint(np.asarray(q) * self.counts_per_rad).astype(np.int64)

    def from_counts(self, c: np.ndarray) -> np.ndarray:
        """Position increments (n,) → joint rad (n,)."""
        return np.asarray(c, dtype=float) / self.counts_per_rad

    def to_counts_per_s(self, qd: np.ndarray) -> np.ndarray:
        """Joint rad/s (n,) → increments/s (n,) int64."""
        return np.rint(np.asarray(qd) * self.counts_per_rad).astype(np.int64)

    def from_counts_per_s(self, v: np.ndarray) -> np.ndarray:
        """Increments/s (n,) → joint rad/s (n,)."""
        return np.asarray(v, dtype=float) / self.counts_per_rad

    def to_permille(self, tau: np.ndarray) -> np.ndarray:
        """Joint N·m (n,) → ‰ of rated motor torque (n,) int64, clipped to INTEGER16."""
        p = np.rint(np.asarray(tau) / self.nm_per_permille)
        return np.clip(p, -32768, 32767).astype(np.int64)

    def from_permille(self, p: np.ndarray) -> np.ndarray:
        """‰ of rated motor torque (n,) → joint N·m (n,)."""
        return np.asarray(p, dtype=float) * self.nm_per_permille
