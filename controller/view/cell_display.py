"""Drawing a work cell (obstacles and contact surfaces, base frame, metres) on a viser scene.

Duck-typed on the records of :mod:`controller.cell` (``kind.value`` names the primitive): the
view does not import the cell module, so it works with or without it.
"""

from __future__ import annotations

import numpy as np
from vrc.controller.view.scene import wxyz_position

__all__ = ["draw_cell"]

_OBSTACLE = (200, 40, 40)
_SURFACE = (60, 160, 90)
_NO_SHADOW = {"cast_shadow": False, "receive_shadow": False}  # cheap in software WebGL


def _frame_with_z(z: np.ndarray, origin: np.ndarray) -> np.ndarray:
    z = np.asarray(z, float) / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    t = np.eye(4)
    t[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    t[:3, 3] = origin
    return t


def draw_cell(scene, cell, prefix: str) -> dict:
    """Add the cell's solids under ``prefix``; returns {obstacle or surface name: its main scene
    node handle} (a capsule's end spheres are extra nodes)."""
    drawn: dict = {}
    solid = {"color": _OBSTACLE, "opacity": 0.6, **_NO_SHADOW}
    for ob in getattr(cell, "obstacles", ()):
        kind = ob.kind.value
        name = f"{prefix}/{ob.name}"
        if kind == "sphere":
            drawn[ob.name] = scene.add_icosphere(name, radius=ob.radius, position=ob.center,
                                                 **solid)
        elif kind == "box":
            t = np.eye(4)
            t[:3, :3], t[:3, 3] = ob.rotation, ob.center
            wxyz, pos = wxyz_position(t)
            drawn[ob.name] = scene.add_box(name, dimensions=2 * np.asarray(ob.half), wxyz=wxyz,
                                           position=pos, **solid)
        elif kind == "capsule":
            axis = np.asarray(ob.b) - np.asarray(ob.a)
            wxyz, pos = wxyz_position(_frame_with_z(axis, 0.5 * (ob.a + ob.b)))
            drawn[ob.name] = scene.add_cylinder(name, radius=ob.radius,
                                                height=float(np.linalg.norm(axis)), wxyz=wxyz,
                                                position=pos, **solid)
            for end, p in (("a", ob.a), ("b", ob.b)):
                scene.add_icosphere(f"{name}_{end}", radius=ob.radius, position=p, **solid)
    surface = {"color": _SURFACE, "opacity": 0.45, **_NO_SHADOW}
    for sf in getattr(cell, "surfaces", ()):
        kind = sf.kind.value
        name = f"{prefix}/{sf.name}"
        if kind == "plane":
            wxyz, pos = wxyz_position(_frame_with_z(sf.normal, sf.point))
            drawn[sf.name] = scene.add_box(name, dimensions=(1.2, 1.2, 0.004), wxyz=wxyz,
                                           position=pos, **surface)
        elif kind == "circle":
            drawn[sf.name] = scene.add_cylinder(
                name, radius=sf.radius, height=1.0, side="double",
                position=(sf.center[0], sf.center[1], 0.5), **surface)
        elif kind == "line":
            n = np.asarray(sf.normal, float)
            d = np.array([-n[1], n[0], 0.0])  # along the line, in the x–y plane
            t = np.eye(4)
            t[:3, :3] = np.column_stack([d, n, [0.0, 0.0, 1.0]])
            t[:3, 3] = sf.point
            if np.linalg.det(t[:3, :3]) < 0:
                t[:3, 0] = -d
            wxyz, pos = wxyz_position(t)
            drawn[sf.name] = scene.add_box(name, dimensions=(1.5, 0.004, 1.0), wxyz=wxyz,
                                           position=pos, **surface)
    return drawn
