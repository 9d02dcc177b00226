"""Emulated CiA 402 servo drives on CAN: profile, drive nodes, motor models, the arm's physics
(plant), the lock-step bus and the bus-timing model. Imports nothing else of the project.

Public API: see ``drives/API.md``.
"""

from vrc.drives.axis import AxisParams, Scaling
from vrc.drives.bus import CycleStats, LockstepBus, LockstepChannel
from vrc.drives.errors import BusLoadError, ConfigurationError, DriveError
from vrc.drives.plant import ArmDynamics, ExternalForce, Plant
from vrc.drives.system import DriveSystem, PlantState
from vrc.drives.timing import (
    BusLoadWarning,
    BusTiming,
    FrameSpec,
    check_cycle,
    cycle_load,
    servo_cycle,
)

__all__ = [
    "ArmDynamics",
    "AxisParams",
    "BusLoadError",
    "BusLoadWarning",
    "BusTiming",
    "ConfigurationError",
    "CycleStats",
    "DriveError",
    "DriveSystem",
    "ExternalForce",
    "FrameSpec",
    "LockstepBus",
    "LockstepChannel",
    "Plant",
    "PlantState",
    "Scaling",
    "check_cycle",
    "cycle_load",
    "servo_cycle",
]
