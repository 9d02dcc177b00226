"""`--fidelity ideal`: a perfect servo behind the control unit's servo interface.

The arm is where the plan says: each cycle's measured state is the reference at that instant, so
motions end when their plan ends (no settling) and the run's cycle times are the planned ones —
what perfect-tracking simulators report, for cycle-time studies of long programs. No bus, no
drives, no plant integration; the joint torque shown is the inverse dynamics of the true arm
(payload included) along the reference, i.e. what a perfect servo would have to apply.

Same interface as :class:`vrc.controller.sim.ServoSim` as the control unit uses it (``start``,
``cycle``, ``close``, ``profile``, ``command_lead``/``position_lead``, ``system`` with
``time``/``tau_joint``/``plant.dynamics``/``hub``, ``master`` with ``state``/``faults``/
``fault_report``/``emergency_stop``), so nothing above it knows which one runs (DESIGN.md
"Fidelity").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from vrc.controller.master import CycleFeedback, Fault, FaultKind, MasterState
from vrc.controller.servo import JointReference, ServoCommand, SetpointKind

__all__ = ["IdealServo", "quiet_stretch"]


@dataclass(frozen=True)
class _Profile:
    """The servo period as the control unit reads it (``ServoSim.profile``'s fields): no bus,
    so nothing of the drive stack is imported."""

    cycle_s: float
    fd: bool = False


@dataclass
class _Plant:
    dynamics: object


class _System:
    """The arm's state as the perfect servo keeps it (the drive system's read-out interface)."""

    hub = None

    def __init__(self, dynamics: object, n: int):
        self.plant = _Plant(dynamics)
        self.time = 0.0
        self.tau_joint = np.zeros(n)
        self.q = np.zeros(n)
        self.qd = np.zeros(n)


class _Master:
    """Always RUNNING until an E-STOP, which a perfect servo completes at once."""

    def __init__(self, clock):
        self.state = MasterState.RUNNING
        self.faults: list[Fault] = []
        self._clock = clock

    def emergency_stop(self, source: str) -> None:
        self.faults.append(Fault(FaultKind.EMERGENCY_STOP, 0, self._clock(), detail=source))
        self.state = MasterState.STOPPED

    def fault_report(self) -> str:
        return "\n".join(f.describe() for f in self.faults)

    def close(self) -> None:
        pass


@dataclass
class IdealServo:
    """A perfect servo for ``robot``; ``plant`` (default the robot) gives the torques shown.

    ``cycle_s`` is the servo period (s): the interpolation period by default, since nothing
    happens between knots.
    """

    robot: object
    plant: object | None = None
    cycle_s: float = 0.01
    listeners: list = field(default_factory=list)
    command_lead: float = 0.0
    position_lead: float = 0.0

    def __post_init__(self) -> None:
        self.profile = _Profile(self.cycle_s)
        self.plant = self.plant if self.plant is not None else self.robot
        self.system: _System | None = None
        self.master: _Master | None = None
        self._zero = np.zeros(self.robot.dof)
        self._held: np.ndarray | None = None

    def start(self, q0: np.ndarray) -> None:
        """Drives on, instantly: the arm holds ``q0`` (n,) rad."""
        self.system = _System(self.plant, self.robot.dof)
        self.system.q = np.array(q0, dtype=float)
        self.master = _Master(lambda: self.system.time)
        self._held = None
        self._cycles = 0

    def cycle(self, ref_cmd: JointReference, ref_pos: JointReference, periods: int = 1
              ) -> tuple[CycleFeedback, ServoCommand]:
        """The arm reaches ``ref_cmd`` (the reference now; leads are zero) and the clock moves
        ``periods`` periods (more than one: the control unit skipped quiet cycles, see
        :func:`quiet_stretch`); after an E-STOP it stays where it stopped."""
        system, master = self.system, self.master
        if master.state is MasterState.STOPPED:
            if self._held is None:
                self._held = system.q.copy()
            q, qd, qdd = self._held, self._zero, self._zero
        else:
            q, qd, qdd = ref_cmd.q, ref_cmd.qd, ref_cmd.qdd
        inverse = getattr(system.plant.dynamics, "inverse_dynamics", None)
        tau = inverse(q, qd, qdd) if inverse is not None else np.zeros(len(q))
        fb = CycleFeedback(system.time, q, qd, tau, (), True)
        system.q, system.qd, system.tau_joint = q, qd, tau
        self._cycles += periods
        system.time = self._cycles * self.cycle_s  # a count, like the drives' clock: no drift
        return fb, ServoCommand(SetpointKind.POSITION, q, self._zero, tau)

    def cycle_times(self, k: int) -> np.ndarray:
        """(k + 1,) s: the clock at the starts of the next ``k`` cycles, and after the last one:
        exactly the values :meth:`cycle` sets (a count of periods times the period)."""
        return (self._cycles + np.arange(k + 1, dtype=np.int64)) * self.cycle_s

    def close(self) -> None:
        """Nothing to release."""
        self.master = None


def quiet_stretch(plant, robot, trajectory, taus: np.ndarray, rate: float
                  ) -> tuple[np.ndarray, float]:
    """What a perfect servo records over cycles the control unit skips: the reference of each
    at path times ``taus`` (k,) s of ``trajectory`` (the running plan, path clock at the steady
    ``rate``), returned as (peak |joint torque| (n,) N·m of ``plant``'s inverse dynamics along
    it, largest TCP distance [m] between the plan's Cartesian pose and ``robot.fk`` of its
    joints, 0 for joint-space plans) — the same figures the cycles would have recorded one by
    one (``ControlUnit._record``)."""
    s = trajectory.sample_many(taus)
    qd = s.qd * rate if rate != 1.0 else s.qd
    qdd = s.qdd * (rate * rate) if rate != 1.0 else s.qdd
    peak = np.zeros(s.q.shape[1])
    many = getattr(plant, "inverse_dynamics_many", None)
    inverse = getattr(plant, "inverse_dynamics", None)
    if many is not None:
        peak = np.abs(many(s.q, qd, qdd)).max(axis=0)
    elif inverse is not None:
        for q, v, a in zip(s.q, qd, qdd, strict=True):
            np.maximum(peak, np.abs(inverse(q, v, a)), out=peak)
    path_err = 0.0
    if s.pose is not None:
        for q, pose in zip(s.q, s.pose, strict=True):
            path_err = max(path_err, float(np.linalg.norm(pose[:3, 3] - robot.fk(q)[:3, 3])))
    return peak, path_err
