"""Shared fixtures of the planner tests: the three built-in robots, loaded once."""

from __future__ import annotations

import functools

import pytest
from vrc.controller.model import load_robot

ROBOTS = ("puma560", "planar2r", "industrial6")


@functools.cache
def robot(name: str):
    """The built-in robot ``name`` (cached: loading builds a Pinocchio model)."""
    return load_robot(name)


@pytest.fixture(params=ROBOTS)
def any_robot(request):
    return robot(request.param)


#: a comfortable start configuration per robot (away from singularities and limits), rad
READY = {
    "puma560": (0.2, 0.8, -2.8, 0.3, 0.7, 0.2),
    "planar2r": (0.3, 1.2),
    "industrial6": (0.3, 0.9, -0.5, 0.3, 0.6, 0.3),
}


def ready(robot_obj):
    """The READY joints (n,) of a built-in robot."""
    import numpy as np

    return np.array(READY[robot_obj.name], dtype=float)
