"""The arm as geometry: a visual model built from the DH table and the link masses.

Each link is drawn in its *link frame*, the frame of the Pinocchio joint that moves it (see
:mod:`controller.model.dh`): origin on joint axis i, z along that axis. Link i runs from there
along z by ``d_i`` and then along x by ``a_i`` to DH frame i, where the housing of joint i+1
sits. Links are cylinders (capsules: cylinder plus end spheres) whose radius grows with the cube
root of the link mass, scaled by the arm's reach, so a heavy upper arm looks heavier than a wrist.
A link whose robot file names a ``mesh`` is drawn with that mesh instead of its capsule.

The same record feeds the 3-D web view, the offscreen video renderer and the URDF export, so all
three show the same arm. Poses are (4, 4) homogeneous transforms in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
import pinocchio as pin

__all__ = ["ArmKinematics", "LinkVisual", "Shape", "ShapeKind", "VisualModel", "visual_model"]


class ShapeKind(Enum):
    """Primitive solids (the ones URDF, viser and the offscreen renderer all have)."""

    CYLINDER = "cylinder"  # axis along the shape's local z, centred on its origin
    SPHERE = "sphere"
    BOX = "box"  # size (3,) edge lengths, centred
    MESH = "mesh"  # a mesh file named by the robot file (``mesh``), vertices in metres


@dataclass(frozen=True, eq=False)
class Shape:
    """One solid in its link frame: ``pose`` (4, 4), ``radius`` and ``length`` in m (cylinder:
    both; sphere: radius), ``size`` (3,) m for boxes, ``color`` RGB 0..255."""

    kind: ShapeKind
    pose: np.ndarray
    radius: float = 0.0
    length: float = 0.0
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[int, int, int] = (230, 120, 20)
    mesh: str = ""  # MESH: the file (absolute path)


@dataclass(frozen=True)
class LinkVisual:
    """The solids of one body: ``index`` 0 is the fixed base, i = 1..n the link moved by joint
    i; ``segments`` are the link's centre lines as (start (3,), end (3,)) pairs in the link
    frame (for wire-frame renderers), ``radius`` the link's drawing radius (m)."""

    name: str
    index: int
    shapes: tuple[Shape, ...]
    segments: tuple[tuple[np.ndarray, np.ndarray], ...]
    radius: float


@dataclass(frozen=True)
class VisualModel:
    """The visual model of a robot: base plus one :class:`LinkVisual` per joint, and the tool
    (flange → TCP) drawn on the last link."""

    robot: str
    links: tuple[LinkVisual, ...]
    reach: float


_ORANGE = (230, 120, 20)
_DARK = (60, 60, 70)
_GREY = (150, 150, 160)


def _translation(p) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = p
    return t


def _cylinder_between(p0: np.ndarray, p1: np.ndarray, radius: float, color) -> Shape | None:
    """A cylinder whose axis runs from p0 to p1 (3,), or None when they coincide."""
    axis = np.asarray(p1, float) - np.asarray(p0, float)
    length = float(np.linalg.norm(axis))
    if length < 1e-9:
        return None
    z = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = 0.5 * (np.asarray(p0, float) + np.asarray(p1, float))
    return Shape(ShapeKind.CYLINDER, pose, radius=radius, length=length, color=color)


def visual_model(robot) -> VisualModel:
    """The visual model of a :class:`controller.model.Robot` (capsules from its DH table)."""
    spec = robot.spec
    reach = max(robot.reach(), 0.2)
    masses = np.array([j.mass for j in spec.joints])
    radii = np.maximum(0.045 * reach * np.cbrt(masses / masses.max()), 0.012 * reach)
    links: list[LinkVisual] = []
    # base: a pedestal under the first axis and the housing of joint 1
    r0 = float(1.3 * radii[0])
    base_h = 0.06 * reach
    pedestal = Shape(ShapeKind.CYLINDER, _translation([0.0, 0.0, -0.5 * base_h]), radius=r0 * 1.4,
                     length=base_h, color=_DARK)
    links.append(LinkVisual("base_link", 0, (pedestal,), (), r0))
    n = len(spec.joints)
    for i, joint in enumerate(spec.joints, 1):
        r = float(radii[i - 1])
        origin = np.zeros(3)
        elbow = np.array([0.0, 0.0, joint.d])
        end = np.array([joint.a, 0.0, joint.d])
        shapes: list[Shape] = []
        # housing of joint i: a short fat cylinder on its axis (z of this frame)
        shapes.append(Shape(ShapeKind.CYLINDER, np.eye(4), radius=1.15 * r, length=2.4 * r,
                            color=_GREY))
        segments = []
        for p0, p1 in ((origin, elbow), (elbow, end)):
            cyl = _cylinder_between(p0, p1, r, _ORANGE)
            if cyl is not None:
                if not joint.mesh:
                    shapes.append(cyl)
                segments.append((p0.copy(), p1.copy()))
        if joint.mesh:
            # the robot file's mesh replaces the capsule; like the link's inertial data it is
            # given in DH frame i, which sits at Tz(d)·Tx(a)·Rx(α) in the link frame
            dh_i = np.eye(4)
            dh_i[:3, :3] = pin.rpy.rpyToMatrix(joint.alpha, 0.0, 0.0)
            dh_i[:3, 3] = end
            shapes.append(Shape(ShapeKind.MESH, dh_i, mesh=joint.mesh, color=_ORANGE))
        else:
            for p in (elbow, end):
                shapes.append(Shape(ShapeKind.SPHERE, _translation(p), radius=r, color=_ORANGE))
        if i == n:
            # flange disc at DH frame n, and the tool from the flange to the TCP
            flange = np.eye(4)
            flange[:3, :3] = pin.rpy.rpyToMatrix(joint.alpha, 0.0, 0.0)
            flange[:3, 3] = end
            disc = flange @ _translation([0.0, 0.0, 0.1 * r])
            shapes.append(Shape(ShapeKind.CYLINDER, disc, radius=1.1 * r, length=0.2 * r,
                                color=_DARK))
            tcp = (flange @ robot.tool)[:3, 3]
            tool = _cylinder_between(end, tcp, 0.5 * r, _DARK)
            if tool is not None:
                shapes.append(tool)
                segments.append((end.copy(), tcp.copy()))
        links.append(LinkVisual(f"link{i}", i, tuple(shapes), tuple(segments), r))
    return VisualModel(robot.name, tuple(links), reach)


class ArmKinematics:
    """Link frames of a robot, on a Pinocchio data object of its own.

    The view samples the arm from its own thread; Pinocchio's ``Data`` is scratch memory, so
    sharing the controller's would race with the control loop. This owns a separate one.
    """

    def __init__(self, robot):
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.tool_id = self.model.getFrameId("tool")
        self.flange_id = self.model.getFrameId("flange")

    def link_frames(self, q: np.ndarray) -> np.ndarray:
        """Poses (n + 1, 4, 4) in the base frame: [0] the base (identity), [i] link i's frame
        (the frame of joint i, turned by q_i) for joints q (n,) rad."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        out = np.empty((self.model.njoints, 4, 4))
        for i in range(self.model.njoints):
            out[i] = self.data.oMi[i].homogeneous
        return out

    def tool(self, q: np.ndarray) -> np.ndarray:
        """Tool (TCP) pose (4, 4) in the base frame, as :meth:`Robot.fk`."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return pin.updateFramePlacement(self.model, self.data, self.tool_id).homogeneous.copy()

    def flange(self, q: np.ndarray) -> np.ndarray:
        """Flange (DH frame n) pose (4, 4) in the base frame."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return pin.updateFramePlacement(self.model, self.data, self.flange_id).homogeneous.copy()
