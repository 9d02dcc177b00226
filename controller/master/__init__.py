"""CANopen master of the CiA 402 drives: boot, SDO set-up, cyclic PDO exchange, supervision."""

from vrc.controller.master.errors import BootError, ConfigurationError, MasterError
from vrc.controller.master.master import CanopenMaster, CycleFeedback, MasterConfig, MasterState
from vrc.controller.master.pdo import PdoEntry, PdoLayout, build_images
from vrc.controller.master.supervision import Fault, FaultKind, HeartbeatConsumer

__all__ = [
    "BootError",
    "CanopenMaster",
    "ConfigurationError",
    "CycleFeedback",
    "Fault",
    "FaultKind",
    "HeartbeatConsumer",
    "MasterConfig",
    "MasterError",
    "MasterState",
    "PdoEntry",
    "PdoLayout",
    "build_images",
]
