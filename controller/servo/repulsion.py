"""Khatib's obstacle repulsion (seed 000): a synthetic force F_r = Σ K / r_iⁿ on the arm.

The links are capsules (the segments of ``Robot.link_points`` with the radius ``link_radius``);
for every link and obstacle of the work cell the closest points give the clearance r (m, gap
between the capsule and the obstacle's surface). Within the cut-off distance ρ₀ the link point
is pushed away from the obstacle with

    |F| = K (1/rⁿ − 1/ρ₀ⁿ)          (N; zero at r = ρ₀ so the force switches on continuously)

— the seed's K_i / r_iⁿ with the cut-off that Khatib's FIRAS function uses — and mapped to joint
torques through the transposed Jacobian of that point, τ_r = Σ J_p(q)ᵀ F. Beyond ρ₀ an obstacle
costs one bounding-sphere test per link.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Clearance", "ObstacleRepulsion"]

#: clearances below this (m) are clamped for the force law, which would otherwise diverge
MIN_CLEARANCE = 1e-3


@dataclass(frozen=True)
class Clearance:
    """The smallest clearance (m) between the arm's link capsules and the obstacles: which
    ``obstacle`` and ``link`` (1 … n + 1, n + 1 = tool), and the two closest points (3,)."""

    distance: float
    obstacle: str
    link: int
    on_link: np.ndarray
    on_obstacle: np.ndarray


class ObstacleRepulsion:
    """Repulsive joint torques and clearances of ``robot``'s links against ``obstacles``.

    ``gain`` K (N·mⁿ), ``exponent`` n, ``cutoff`` ρ₀ (m), ``link_radius`` (m).
    """

    def __init__(self, robot: object, obstacles: tuple, gain: float, exponent: float,
                 cutoff: float, link_radius: float) -> None:
        self.robot = robot
        self.obstacles = tuple(obstacles)
        self.gain = float(gain)
        self.exponent = float(exponent)
        self.cutoff = float(cutoff)
        self.link_radius = float(link_radius)
        self._offset = self.cutoff ** -self.exponent
        self.last: Clearance | None = None

    def _segments(self, pts: np.ndarray):
        """(link index, a, b) of the link segments; a zero-length segment (DH frames whose
        origins coincide, e.g. a spherical wrist's) is its neighbour's end point, already
        counted, and is skipped so that a point is not repelled twice."""
        for i in range(1, len(pts)):
            a, b = pts[i - 1], pts[i]
            if i > 1 and float(np.linalg.norm(b - a)) < 1e-9:
                continue
            yield i, a, b

    def pair_clearances(self, q: np.ndarray) -> list[Clearance]:
        """Every (link segment, obstacle) pair's clearance at joints ``q`` (n,) rad."""
        out = []
        for i, a, b in self._segments(self.robot.link_points(q)):
            for obs in self.obstacles:
                gap, on_link, on_obs = obs.distance_to_segment(a, b)
                out.append(Clearance(gap - self.link_radius, obs.name, i, on_link, on_obs))
        return out

    def _pairs(self, q: np.ndarray, within: float):
        """(link index, obstacle, gap record) for pairs closer than ``within`` m."""
        for i, a, b in self._segments(self.robot.link_points(q)):
            mid, half = 0.5 * (a + b), 0.5 * float(np.linalg.norm(b - a))
            for obs in self.obstacles:
                # A cheap bound first: the capsule's and the obstacle's bounding spheres.
                reach = half + self.link_radius + obs.bounding_radius + within
                if float(np.linalg.norm(mid - obs.bounding_center)) > reach:
                    continue
                gap, on_link, on_obs = obs.distance_to_segment(a, b)
                yield i, obs, gap - self.link_radius, on_link, on_obs

    def clearance(self, q: np.ndarray) -> Clearance | None:
        """The smallest clearance at joints ``q`` (n,) rad (None without obstacles)."""
        pairs = self.pair_clearances(q)
        return min(pairs, key=lambda c: c.distance) if pairs else None

    def torque(self, q: np.ndarray) -> np.ndarray:
        """τ_r (n,) N·m at joints ``q`` (n,) rad: the sum of J_pᵀ F over every link–obstacle
        pair within the cut-off. :attr:`last` is then the nearest pair within the cut-off's
        reach (None when every obstacle is farther)."""
        tau = np.zeros(self.robot.dof)
        self.last = None
        if not self.obstacles or self.gain == 0.0:
            return tau
        for link, _obs, r, on_link, on_obs in self._pairs(q, self.cutoff):
            if self.last is None or r < self.last.distance:
                self.last = Clearance(r, _obs.name, link, on_link, on_obs)
            if r >= self.cutoff:
                continue
            away = on_link - on_obs
            norm = float(np.linalg.norm(away))
            if r + self.link_radius <= 0.0 or norm < 1e-12:
                # the axis touches or enters the solid: push away from the obstacle's centre
                away = on_link - _obs.bounding_center
                norm = float(np.linalg.norm(away)) or 1.0
            rr = max(r, MIN_CLEARANCE)
            force = self.gain * (rr ** -self.exponent - self._offset) * away / norm
            tau += self.robot.point_jacobian(q, link, on_link).T @ force
        return tau
