"""The largest TCP path error of a block of bus cycles, as the cycles would find it one by one.

Each cycle measures the distance between the plan's commanded TCP position and the tool
position of the measured joints (``robot.fk``, Pinocchio; for a joint-space plan the commanded
position is ``robot.fk`` of the plan's joints too), and the run reports the largest. A block of
a few hundred cycles would need one or two Pinocchio calls per cycle for that one number, while
only the cycles that can raise the largest matter.

:class:`ToolPositions` computes the tool positions of many joint vectors at once (numpy over the
cycles, for a serial chain of revolute-Z joints: the same chain as Pinocchio's model, the floats
within ~1e-15 m of Pinocchio's); :func:`block_max_error` uses them only to pick the cycles
whose distance can reach the largest so far (within a margin a million times the difference)
and measures those exactly as a cycle does — so the figure is the very float cycle by cycle
gives.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["MARGIN_M", "SCREEN_MIN", "ToolPositions", "block_max_error"]

#: cycles from which screening a block pays (its numpy calls cost about as much as Pinocchio
#: for a hundred cycles)
SCREEN_MIN = 96

#: m: a cycle whose screened distance is this much below the largest exact one cannot exceed
#: it (the screen differs from Pinocchio by ~1e-15 m; checked at every block's top cycle)
MARGIN_M = 1e-9


class ToolPositions:
    """Tool positions (k, 3) m of joint vectors (k, n) rad of ``robot`` (its Pinocchio model and
    tool frame), all at once. :meth:`of` gives None for a model that is not a serial chain of
    revolute-Z joints with the tool on the last joint."""

    def __init__(self, rot: np.ndarray, pos: np.ndarray, tool: np.ndarray):
        self.rot, self.pos, self.tool = rot, pos, tool  # (n, 3, 3), (n, 3), (3,)

    @classmethod
    def of(cls, robot) -> ToolPositions | None:
        model = getattr(robot, "model", None)
        tool_id = getattr(robot, "_tool_id", None)
        if model is None or tool_id is None:
            return None
        n = robot.dof
        try:
            chain = model.nq == n and model.njoints == n + 1 and all(
                model.joints[i].shortname() == "JointModelRZ" and model.parents[i] == i - 1
                for i in range(1, n + 1))
            frame = model.frames[tool_id]
        except (AttributeError, IndexError, TypeError):
            return None
        if not chain or frame.parentJoint != n:
            return None
        placements = [model.jointPlacements[i] for i in range(1, n + 1)]
        return cls(np.array([m.rotation for m in placements]),
                   np.array([m.translation for m in placements]),
                   np.array(frame.placement.translation, dtype=float))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """(k, 3) tool positions at joints ``q`` (k, n): from the tool back to the base,
        v ← t_i + A_i · Rz(q_i) · v (a vector per cycle, no rotation matrices)."""
        c, s = np.cos(q), np.sin(q)
        v = np.broadcast_to(self.tool, (len(q), 3))
        w = np.empty((len(q), 3))
        for i in range(len(self.pos) - 1, -1, -1):
            x, y = v[:, 0], v[:, 1]
            w[:, 0] = c[:, i] * x - s[:, i] * y
            w[:, 1] = s[:, i] * x + c[:, i] * y
            w[:, 2] = v[:, 2]
            v = w @ self.rot[i].T + self.pos[i]
        return v


def block_max_error(largest: float, screen: np.ndarray,
                    exact: Callable[[int], float]) -> tuple[float, bool]:
    """The largest of ``largest`` and each cycle's exact error ``exact(j)`` (m) over the cycles
    ``j`` of a block whose screened errors are ``screen`` (k,) m, measuring exactly only the
    cycles that can matter: the screen's top cycle first, then every cycle within
    :data:`MARGIN_M` of the largest found. Returns (largest, screen_ok); screen_ok is False when
    the top cycle's exact error differs from its screen by more than a tenth of the margin (the
    screen is wrong for this robot: every cycle was then measured exactly)."""
    k = len(screen)
    if k == 0:
        return largest, True
    top = int(np.argmax(screen))
    first = exact(top)
    if not abs(first - float(screen[top])) < 0.1 * MARGIN_M or math.isnan(first):
        return max(largest, first, *(exact(j) for j in range(k) if j != top)), False
    best = max(largest, first)
    for j in np.flatnonzero(screen >= best - MARGIN_M).tolist():
        if j != top:
            best = max(best, exact(j))
    return best, True
