"""URDF export of a robot model (`vrc robots export-urdf NAME`).

The URDF is written from the Pinocchio model the controller itself uses, so its kinematics are
the DH model's by construction: joint ``Ji`` is revolute about its own z with the origin of
Pinocchio joint i's placement; each link carries its mass, centre of mass and inertia tensor
(about the centre of mass, in link-frame axes) and the capsules of
:func:`controller.model.visual.visual_model` as visual geometry. Two fixed joints add the
``flange`` and ``tool`` links. Numbers are written with 17 significant digits so a reader
(Pinocchio, ROS's urdfdom) rebuilds the same transforms to rounding.

Not in URDF, so not exported: reflected rotor inertia (armature), friction, gear ratios, servo
gains and gravity (URDF assumes −9.81 m/s² along z).
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin
from vrc.controller.model.visual import Shape, ShapeKind, visual_model

__all__ = ["robot_urdf"]


def _num(v: float) -> str:
    text = f"{float(v):.17g}"
    return "0" if text in ("-0", "0") else text


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _origin(t: np.ndarray) -> str:
    rpy = pin.rpy.matrixToRpy(np.asarray(t[:3, :3], dtype=float))
    return f'<origin xyz="{_vec(t[:3, 3])}" rpy="{_vec(rpy)}"/>'


def _geometry(shape: Shape) -> str:
    if shape.kind is ShapeKind.CYLINDER:
        return f'<cylinder radius="{_num(shape.radius)}" length="{_num(shape.length)}"/>'
    if shape.kind is ShapeKind.SPHERE:
        return f'<sphere radius="{_num(shape.radius)}"/>'
    if shape.kind is ShapeKind.MESH:
        return f"<mesh filename={quoteattr(Path(shape.mesh).as_uri())}/>"
    return f'<box size="{_vec(shape.size)}"/>'


def _material(color) -> str:
    key = "c{:02x}{:02x}{:02x}".format(*color)
    rgba = " ".join(f"{c / 255:.4g}" for c in color) + " 1"
    return f'<material name="{key}"><color rgba="{rgba}"/></material>'


def robot_urdf(robot) -> str:
    """The URDF document (str) of a :class:`controller.model.Robot` (payload not included)."""
    model = robot.model
    visual = visual_model(robot)
    out = ['<?xml version="1.0"?>', f"<robot name={quoteattr(robot.name)}>",
           f"  <!-- exported by vrc from the robot file of {robot.name}: DH table, link "
           "inertias, capsule visuals -->"]

    def link(name: str, inertia: pin.Inertia | None, shapes) -> None:
        out.append(f"  <link name={quoteattr(name)}>")
        if inertia is not None and inertia.mass > 0:
            i = inertia.inertia
            out.append("    <inertial>")
            out.append(f'      <origin xyz="{_vec(inertia.lever)}" rpy="0 0 0"/>')
            out.append(f'      <mass value="{_num(inertia.mass)}"/>')
            out.append(f'      <inertia ixx="{_num(i[0, 0])}" ixy="{_num(i[0, 1])}" '
                       f'ixz="{_num(i[0, 2])}" iyy="{_num(i[1, 1])}" iyz="{_num(i[1, 2])}" '
                       f'izz="{_num(i[2, 2])}"/>')
            out.append("    </inertial>")
        for s in shapes:
            out.append("    <visual>")
            out.append(f"      {_origin(s.pose)}")
            out.append(f"      <geometry>{_geometry(s)}</geometry>")
            out.append(f"      {_material(s.color)}")
            out.append("    </visual>")
        out.append("  </link>")

    link("base_link", None, visual.links[0].shapes)
    parent = "base_link"
    n = robot.dof
    for i in range(1, n + 1):
        child = f"link{i}"
        name = model.names[i]
        out.append(f"  <joint name={quoteattr(name)} type=\"revolute\">")
        out.append(f"    <parent link={quoteattr(parent)}/>")
        out.append(f"    <child link={quoteattr(child)}/>")
        out.append(f"    {_origin(model.jointPlacements[i].homogeneous)}")
        out.append('    <axis xyz="0 0 1"/>')
        out.append(f'    <limit lower="{_num(model.lowerPositionLimit[i - 1])}" '
                   f'upper="{_num(model.upperPositionLimit[i - 1])}" '
                   f'effort="{_num(model.effortLimit[i - 1])}" '
                   f'velocity="{_num(model.velocityLimit[i - 1])}"/>')
        out.append("  </joint>")
        link(child, model.inertias[i], visual.links[i].shapes)
        parent = child
    for frame_name, parent_link in (("flange", f"link{n}"), ("tool", "flange")):
        fid = model.getFrameId(frame_name)
        placement = model.frames[fid].placement
        if frame_name == "tool":  # relative to the flange
            placement = model.frames[model.getFrameId("flange")].placement.inverse() * placement
        out.append(f'  <joint name="{frame_name}_joint" type="fixed">')
        out.append(f'    <parent link="{parent_link}"/>')
        out.append(f'    <child link="{frame_name}"/>')
        out.append(f"    {_origin(placement.homogeneous)}")
        out.append("  </joint>")
        out.append(f'  <link name="{frame_name}"/>')
    out.append("</robot>")
    return "\n".join(out) + "\n"
