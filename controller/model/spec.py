"""Robot description files: TOML schema, validation and the frozen :class:`RobotSpec` record.

Schema (every key is required unless a default is given; angles in degrees in the file, SI
everywhere in Python)::

    [robot]
    name = "puma560"                 # identifier used by `load_robot`
    description = "..."              # one line
    source = "..."                   # where the parameters come from
    illustrative = false             # true when the numbers are not from a real robot
    gravity = [0.0, 0.0, -9.81]      # m/s², base frame
    nominal_payload = 2.5            # kg, rated payload at the tool
    home_deg = [0, 45, -135, 0, -90, 0]   # optional: joints where the arm starts (default 0)

    [tool]                           # tool frame relative to the flange (last DH frame)
    xyz = [0.0, 0.0, 0.0]            # m
    zyz_deg = [0.0, 0.0, 0.0]        # Z-Y-Z Euler angles, degrees

    [[joint]]                        # one table per joint, base to tip; revolute joints
    name = "J1"
    d = 0.0                          # standard DH: T = Rz(θ + offset)·Tz(d)·Tx(a)·Rx(α)
    a = 0.0                          # m
    alpha_deg = 90.0
    offset_deg = 0.0                 # DH θ = q + offset
    q_min_deg = -160.0               # joint position limits
    q_max_deg = 160.0
    qd_max_deg_s = 150.0             # joint-side velocity, acceleration and jerk limits
    qdd_max_deg_s2 = 600.0
    qddd_max_deg_s3 = 6000.0
      [joint.link]                   # inertial parameters of link i, in DH frame i
      mass = 17.4                    # kg, > 0
      com = [-0.3638, 0.006, 0.2275] # m
      inertia = [Ixx, Iyy, Izz, Ixy, Iyz, Ixz]   # kg·m² about the COM; positive definite
      mesh = "meshes/link1.stl"      # optional: drawn instead of capsules (path relative to this
                                     # file; metres, in the frame of joint i turned by q_i)
      [joint.motor]
      gear_ratio = 107.815           # motor turns per joint turn, > 0
      rotor_inertia = 200e-6         # kg·m², motor side
      rated_torque = 0.6             # N·m, motor side
      peak_torque = 1.7              # N·m, motor side (>= rated)
      encoder_counts = 65536         # counts per motor turn
      viscous = 0.817e-3             # N·m·s/rad, motor side
      coulomb = [0.126, 0.071]       # N·m, motor side: magnitude for +q̇ and for −q̇ (or one number)

    [gains]                          # default servo gains, one value per joint
    ct_kp = [...]                    # computed torque, 1/s²
    ct_kd = [...]                    # computed torque, 1/s
    pd_kp = [...]                    # PD + gravity, N·m/rad (joint side)
    pd_kd = [...]                    # PD + gravity, N·m·s/rad
    pos_kp = [...]                   # drive position loop, 1/s
    vel_kp = [...]                   # drive velocity PI, N·m·s/rad (motor side)
    vel_ki = [...]                   # drive velocity PI integral, 1/s

    [cartesian]                      # optional: Cartesian laws (seed 000), one value per row
    task = ["x", "y", "z", "rx", "ry", "rz"]   # task-space rows: tool position, rotation vector
    kp = [...]                       # 1/s², Cartesian stiffness of the error law
    kv = [...]                       # 1/s, Cartesian damping of the error law
    singular_sigma = 0.02            # damped inverse below this smallest singular value of J
    damping_max = 0.05               # damping factor at σ_min = 0 (variable damping, Chiaverini)
    link_radius = 0.06               # m, the links as capsules for obstacle clearance
    repulsion_gain = 2.0e-3          # Khatib's K, N·m^n
    repulsion_exponent = 2           # Khatib's n
    repulsion_cutoff = 0.10          # m: no repulsion beyond this clearance
    force_ki = 20.0                  # 1/s: integral of the force error (hybrid law), 0 = open loop
    force_kv = 40.0                  # 1/s: damping of the normal motion (hybrid law)

Without a ``[cartesian]`` table, the task is every row the arm can serve (x, y for a 2-joint
arm, all six otherwise) with the gains kp = 400, kv = 40 (ω = 20 rad/s, critically damped).

Validation errors are one line naming the file, the field and the bad value.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from vrc.controller.errors import RobotFileError
from vrc.controller.toml_table import TomlTable

__all__ = ["TASK_ROWS", "CartesianSpec", "GainSpec", "JointSpec", "RobotSpec", "parse_robot_data",
           "parse_robot_file", "parse_robot_text"]


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint: DH row, limits, link inertia and motor (SI units, radians)."""

    name: str
    d: float
    a: float
    alpha: float
    offset: float
    q_min: float
    q_max: float
    qd_max: float
    qdd_max: float
    qddd_max: float
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]  # Ixx Iyy Izz Ixy Iyz Ixz
    gear_ratio: float
    rotor_inertia: float
    rated_torque: float
    peak_torque: float
    encoder_counts: int
    viscous: float
    coulomb_pos: float
    coulomb_neg: float
    mesh: str = ""  # optional visual mesh of the link (absolute path), in the link frame, m


@dataclass(frozen=True)
class GainSpec:
    """Default servo gains, each a tuple with one value per joint (units in the module doc)."""

    ct_kp: tuple[float, ...]
    ct_kd: tuple[float, ...]
    pd_kp: tuple[float, ...]
    pd_kd: tuple[float, ...]
    pos_kp: tuple[float, ...]
    vel_kp: tuple[float, ...]
    vel_ki: tuple[float, ...]


TASK_ROWS = ("x", "y", "z", "rx", "ry", "rz")


@dataclass(frozen=True)
class CartesianSpec:
    """Gains of the Cartesian laws: ``task`` row indices into (x, y, z, rx, ry, rz); ``kp``,
    ``kv`` one per row (1/s², 1/s); damped inverse, link capsules and Khatib repulsion."""

    task: tuple[int, ...]
    kp: tuple[float, ...]
    kv: tuple[float, ...]
    singular_sigma: float = 0.02
    damping_max: float = 0.05
    link_radius: float = 0.06
    repulsion_gain: float = 2.0e-3
    repulsion_exponent: float = 2.0
    repulsion_cutoff: float = 0.10
    force_ki: float = 20.0
    force_kv: float = 40.0

    @classmethod
    def default_for(cls, dof: int) -> CartesianSpec:
        """x, y for a 2-joint arm, all six rows otherwise; kp = 400, kv = 40."""
        task = (0, 1) if dof == 2 else tuple(range(min(dof, 6)))
        return cls(task, (400.0,) * len(task), (40.0,) * len(task))


@dataclass(frozen=True)
class RobotSpec:
    """A validated robot description (the content of one TOML file)."""

    name: str
    description: str
    source: str
    illustrative: bool
    gravity: tuple[float, float, float]
    nominal_payload: float
    tool_xyz: tuple[float, float, float]
    tool_zyz: tuple[float, float, float]  # radians
    joints: tuple[JointSpec, ...]
    home: tuple[float, ...]  # radians, one per joint: where the arm starts
    gains: GainSpec
    path: str = field(default="", compare=False)
    cartesian: CartesianSpec | None = None

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.joints)


_TOP_KEYS = {"robot", "tool", "joint", "gains", "cartesian"}
_ROBOT_KEYS = {"name", "description", "source", "illustrative", "gravity", "nominal_payload",
               "home_deg"}
_TOOL_KEYS = {"xyz", "zyz_deg"}
_JOINT_KEYS = {
    "name", "d", "a", "alpha_deg", "offset_deg", "q_min_deg", "q_max_deg", "qd_max_deg_s",
    "qdd_max_deg_s2", "qddd_max_deg_s3", "link", "motor",
}
_LINK_KEYS = {"mass", "com", "inertia", "mesh"}
_MOTOR_KEYS = {
    "gear_ratio", "rotor_inertia", "rated_torque", "peak_torque", "encoder_counts", "viscous",
    "coulomb",
}
_GAIN_KEYS = ("ct_kp", "ct_kd", "pd_kp", "pd_kd", "pos_kp", "vel_kp", "vel_ki")


_CARTESIAN_KEYS = {"task", "kp", "kv", "singular_sigma", "damping_max", "link_radius",
                   "repulsion_gain", "repulsion_exponent", "repulsion_cutoff", "force_ki",
                   "force_kv"}


def _cartesian(reader: TomlTable, dof: int) -> CartesianSpec:
    reader.keys(_CARTESIAN_KEYS)
    task_raw = reader.raw("task")
    if not isinstance(task_raw, list) or not task_raw or len(set(task_raw)) != len(task_raw) \
            or any(r not in TASK_ROWS for r in task_raw) or len(task_raw) > dof:
        reader.fail("task", f"must be distinct rows of {', '.join(TASK_ROWS)}, at most one per "
                    f"joint ({dof})", task_raw)
    m = len(task_raw)
    defaults = CartesianSpec.default_for(dof)
    return CartesianSpec(
        task=tuple(TASK_ROWS.index(r) for r in task_raw),
        kp=reader.vector("kp", m, positive=True),
        kv=reader.vector("kv", m, positive=True),
        singular_sigma=reader.number("singular_sigma", defaults.singular_sigma, positive=True),
        damping_max=reader.number("damping_max", defaults.damping_max, positive=True),
        link_radius=reader.number("link_radius", defaults.link_radius, non_negative=True),
        repulsion_gain=reader.number("repulsion_gain", defaults.repulsion_gain,
                                     non_negative=True),
        repulsion_exponent=reader.number("repulsion_exponent", defaults.repulsion_exponent,
                                         positive=True),
        repulsion_cutoff=reader.number("repulsion_cutoff", defaults.repulsion_cutoff,
                                       positive=True),
        force_ki=reader.number("force_ki", defaults.force_ki, non_negative=True),
        force_kv=reader.number("force_kv", defaults.force_kv, non_negative=True),
    )


def _joint(reader: TomlTable) -> JointSpec:
    reader.keys(_JOINT_KEYS)
    link = reader.table("link")
    link.keys(_LINK_KEYS)
    motor = reader.table("motor")
    motor.keys(_MOTOR_KEYS)
    deg = math.radians
    q_min, q_max = reader.number("q_min_deg"), reader.number("q_max_deg")
    if q_min >= q_max:
        reader.fail("q_max_deg", f"must be greater than q_min_deg ({q_min:g})", q_max)
    inertia = link.vector("inertia", 6)
    ixx, iyy, izz, ixy, iyz, ixz = inertia
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if np.linalg.eigvalsh(tensor).min() <= 0.0:
        link.fail("inertia", "must be positive definite", list(inertia))
    coulomb = motor.raw("coulomb")
    if isinstance(coulomb, list):
        c = motor.vector("coulomb", 2)
    else:
        value = motor.number("coulomb", non_negative=True)
        c = (value, value)
    if min(c) < 0:
        motor.fail("coulomb", "magnitudes must not be negative", list(c))
    rated = motor.number("rated_torque", positive=True)
    peak = motor.number("peak_torque", positive=True)
    if peak < rated:
        motor.fail("peak_torque", f"must be at least rated_torque ({rated:g})", peak)
    counts = motor.raw("encoder_counts")
    if isinstance(counts, bool) or not isinstance(counts, int) or counts <= 0:
        motor.fail("encoder_counts", "must be a positive integer", counts)
    return JointSpec(
        name=reader.string("name"),
        d=reader.number("d"),
        a=reader.number("a"),
        alpha=deg(reader.number("alpha_deg")),
        offset=deg(reader.number("offset_deg", 0.0)),
        q_min=deg(q_min),
        q_max=deg(q_max),
        qd_max=deg(reader.number("qd_max_deg_s", positive=True)),
        qdd_max=deg(reader.number("qdd_max_deg_s2", positive=True)),
        qddd_max=deg(reader.number("qddd_max_deg_s3", positive=True)),
        mass=link.number("mass", positive=True),
        com=link.vector("com", 3),
        inertia=inertia,
        gear_ratio=motor.number("gear_ratio", positive=True),
        rotor_inertia=motor.number("rotor_inertia", non_negative=True),
        rated_torque=rated,
        peak_torque=peak,
        encoder_counts=int(counts),
        viscous=motor.number("viscous", non_negative=True),
        coulomb_pos=c[0],
        coulomb_neg=c[1],
        mesh=_mesh_path(link),
    )


def _mesh_path(link: TomlTable) -> str:
    """The link's optional visual mesh (STL, OBJ, PLY, GLB …), relative to the robot file."""
    name = link.string("mesh", "")
    if not name:
        return ""
    base = Path(link.source).parent if link.source not in ("", "<robot>") else Path.cwd()
    path = (base / name).resolve()
    if not path.is_file():
        link.fail("mesh", "file not found", name)
    return str(path)


def parse_robot_text(text: str, source: str = "<robot>") -> RobotSpec:
    """Parse and validate the TOML text of a robot file; raises :class:`RobotFileError`."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{source}: not valid TOML: {exc}") from None
    return parse_robot_data(data, source)


def parse_robot_data(data: dict, source: str = "<robot>") -> RobotSpec:
    """Validate the parsed TOML ``data`` of a robot file (only read, never changed); raises
    :class:`RobotFileError`."""
    top = TomlTable(source, data, "", RobotFileError)
    top.keys(_TOP_KEYS)
    robot = top.table("robot")
    robot.keys(_ROBOT_KEYS)
    tool = top.table("tool") if "tool" in data else TomlTable(source, {}, "tool", RobotFileError)
    tool.keys(_TOOL_KEYS)
    joints_raw = top.raw("joint")
    if not isinstance(joints_raw, list) or not joints_raw:
        top.fail("joint", "must be a non-empty array of [[joint]] tables", joints_raw)
    joints = []
    for i, table in enumerate(joints_raw):
        if not isinstance(table, dict):
            top.fail(f"joint[{i + 1}]", "must be a table", table)
        joints.append(_joint(TomlTable(source, table, f"joint[{i + 1}]", RobotFileError)))
    n = len(joints)
    gains_reader = top.table("gains")
    gains_reader.keys(set(_GAIN_KEYS))
    gains = GainSpec(**{k: gains_reader.vector(k, n, positive=True) for k in _GAIN_KEYS})
    cartesian = _cartesian(top.table("cartesian"), n) if "cartesian" in data else None
    name = robot.string("name")
    if not name.isidentifier():
        robot.fail("name", "must be an identifier", name)
    gravity = robot.vector("gravity", 3, default=[0.0, 0.0, -9.81])
    home = tuple(math.radians(v) for v in robot.vector("home_deg", n, default=[0.0] * n))
    for i, (value, joint) in enumerate(zip(home, joints, strict=True)):
        if not joint.q_min <= value <= joint.q_max:
            robot.fail(f"home_deg[{i}]", f"outside the limits of {joint.name}",
                       math.degrees(value))
    zyz = tool.vector("zyz_deg", 3, default=[0.0, 0.0, 0.0])
    return RobotSpec(
        name=name,
        description=robot.string("description"),
        source=robot.string("source"),
        illustrative=robot.boolean("illustrative"),
        gravity=gravity,  # type: ignore[arg-type]
        nominal_payload=robot.number("nominal_payload", non_negative=True),
        tool_xyz=tool.vector("xyz", 3, default=[0.0, 0.0, 0.0]),  # type: ignore[arg-type]
        tool_zyz=tuple(math.radians(v) for v in zyz),  # type: ignore[arg-type]
        joints=tuple(joints),
        home=home,
        gains=gains,
        path=source,
        cartesian=cartesian,
    )


def parse_robot_file(path: str | Path) -> RobotSpec:
    """Read, parse and validate a robot file; raises :class:`RobotFileError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RobotFileError(f"{path}: cannot read robot file: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise RobotFileError(f"{path}: robot file is not UTF-8 text") from None
    return parse_robot_text(text, str(path))
