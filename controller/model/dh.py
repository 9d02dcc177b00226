"""Standard Denavit–Hartenberg tables to Pinocchio models.

Convention (standard DH): the transform from frame i−1 to frame i is
``A_i(q_i) = Rz(q_i + offset_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)`` and joint i turns about z_{i−1}.

Conversion: Pinocchio joint i is a revolute-Z joint whose frame *is* DH frame i−1 turned by
``q_i + offset_i``. Its placement in the parent joint frame is therefore the fixed part of the
previous row, ``Tz(d_{i−1})·Tx(a_{i−1})·Rx(α_{i−1})·Rz(offset_i)`` (identity part for i = 1).
Link i's inertial parameters are given in DH frame i, which sits at
``Tz(d_i)·Tx(a_i)·Rx(α_i)`` in Pinocchio's joint-i frame; the inertia is appended to joint i with
that placement. The flange (DH frame n) and the tool frame are operational frames on the last
joint. Reflected rotor inertia k_r² I_m goes into ``model.armature`` so CRBA and ABA include it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from vrc.controller.model.spec import RobotSpec

__all__ = ["build_model", "dh_fixed_part"]


def _rot_x(alpha: float) -> np.ndarray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def dh_fixed_part(d: float, a: float, alpha: float) -> pin.SE3:
    """``Tz(d)·Tx(a)·Rx(alpha)`` as an SE3: the part of a DH row after the joint rotation."""
    return pin.SE3(_rot_x(alpha), np.array([a, 0.0, d]))


def _link_inertia(mass: float, com, inertia) -> pin.Inertia:
    ixx, iyy, izz, ixy, iyz, ixz = inertia
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return pin.Inertia(mass, np.asarray(com, dtype=float), tensor)


def build_model(spec: RobotSpec, payload: tuple[float, np.ndarray] | None = None,
                tool: pin.SE3 | None = None) -> tuple[pin.Model, int, int]:
    """Pinocchio model of a robot spec.

    Args:
        spec: validated robot description.
        payload: optional (mass kg, centre of mass (3,) m in the tool frame) point mass.
        tool: tool frame relative to the flange; defaults to the spec's tool.

    Returns:
        (model, flange frame id, tool frame id).
    """
    model = pin.Model()
    model.name = spec.name
    model.gravity = pin.Motion(np.array(spec.gravity), np.zeros(3))
    parent = 0
    previous = pin.SE3.Identity()
    armature = []
    for joint in spec.joints:
        placement = previous * pin.SE3(_rot_z(joint.offset), np.zeros(3))
        jid = model.addJoint(
            parent, pin.JointModelRZ(), placement, joint.name,
            np.array([joint.peak_torque * joint.gear_ratio]),  # max effort, joint side
            np.array([joint.qd_max]),
            np.array([joint.q_min]),
            np.array([joint.q_max]),
        )
        body_placement = dh_fixed_part(joint.d, joint.a, joint.alpha)
        model.appendBodyToJoint(jid, _link_inertia(joint.mass, joint.com, joint.inertia),
                                body_placement)
        armature.append(joint.gear_ratio**2 * joint.rotor_inertia)
        parent = jid
        previous = body_placement
    model.armature = np.array(armature)
    flange = previous
    if tool is None:
        rot = (_rot_z(spec.tool_zyz[0]) @ _rot_y(spec.tool_zyz[1]) @ _rot_z(spec.tool_zyz[2]))
        tool = pin.SE3(rot, np.array(spec.tool_xyz))
    flange_id = model.addFrame(pin.Frame("flange", parent, 0, flange, pin.FrameType.OP_FRAME))
    tool_placement = flange * tool
    tool_id = model.addFrame(pin.Frame("tool", parent, 0, tool_placement, pin.FrameType.OP_FRAME))
    if payload is not None:
        mass, com = payload
        com_in_joint = tool_placement.act(np.asarray(com, dtype=float))
        # A small sphere of radius 5 cm keeps the inertia physical without mattering much.
        radius = 0.05
        sphere = 0.4 * mass * radius**2 * np.eye(3)
        model.appendBodyToJoint(parent, pin.Inertia(mass, com_in_joint, sphere), pin.SE3.Identity())
    return model, flange_id, tool_id


def _rot_y(beta: float) -> np.ndarray:
    c, s = np.cos(beta), np.sin(beta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
