"""What the control unit watches in the work cell during a run: the arm's clearance to the
obstacles and the contact force, per bus cycle (trace columns and the summary's line)."""

from __future__ import annotations

import math

import numpy as np
from vrc.controller.contact import CellContact
from vrc.controller.servo.repulsion import ObstacleRepulsion

__all__ = ["CellMonitor"]


class CellMonitor:
    """Clearances of ``robot``'s links (capsules of its Cartesian ``link_radius``) to the
    ``cell``'s obstacles and the plant's contact with its surfaces (:attr:`contact`, the world
    the plant is given)."""

    columns = ("clearance_m", "f_n")

    def __init__(self, robot: object, cell: object) -> None:
        self.cell = cell
        self.probe = ObstacleRepulsion(robot, cell.obstacles, 0.0, 2.0, 1.0,
                                       robot.cartesian.link_radius)
        self.contact = CellContact(robot, cell) if cell.surfaces else None
        self.min_clearance = math.inf
        self.nearest = ""
        self.max_force = 0.0
        self.cycles = 0

    def sample(self, q: np.ndarray) -> tuple[float, float]:
        """(clearance m or NaN, normal force N) at measured joints ``q`` (n,) rad."""
        self.cycles += 1
        clearance = math.nan
        if self.cell.obstacles:
            c = self.probe.clearance(q)
            clearance = c.distance
            if clearance < self.min_clearance:
                self.min_clearance, self.nearest = clearance, c.obstacle
        force = self.contact.normal_force if self.contact is not None else 0.0
        self.max_force = max(self.max_force, force)
        return clearance, force

    def describe(self) -> str:
        """One line for the summary."""
        parts = []
        if self.cell.obstacles and self.cycles:
            parts.append(f"min clearance {self.min_clearance * 1e3:.1f} mm ({self.nearest}) "
                         f"over {self.cycles} cycles")
        if self.contact is not None:
            parts.append(f"max contact force {self.max_force:.1f} N")
        return "cell: " + ", ".join(parts) if parts else ""
