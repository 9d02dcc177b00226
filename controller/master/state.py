"""The master's records that other parts read without building a master (no python-can, no
canopen): its life-cycle state, its configuration and one cycle's feedback."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from vrc.controller.servo.laws import JointFeedback
from vrc.drives.cia402 import State402


class MasterState(Enum):
    """Life cycle of the master."""

    INIT = "init"
    CONFIGURED = "configured"  # nodes configured, NMT OPERATIONAL, not yet enabled
    ENABLING = "enabling"  # walking the CiA 402 state machine to OPERATION ENABLED
    RUNNING = "running"  # every axis enabled, set-points streamed
    STOPPING = "stopping"  # a fault: quick stop commanded on every axis
    STOPPED = "stopped"  # every axis stopped (power stage off or at rest in quick stop)


@dataclass(frozen=True)
class MasterConfig:
    """What to configure: nodes, cyclic mode, cycle and supervision times (s unless noted)."""

    node_ids: tuple[int, ...]
    torque_mode: bool  # CST (10) when True, else CSP (8)
    feedforward: bool = False  # CSP with velocity offset 0x60B1 and torque offset 0x60B2
    fd: bool = False  # PDOs as CAN FD frames
    cycle_s: float = 0.004  # SYNC period = 0x1006 = 0x60C2
    heartbeat_ms: int = 20  # 0x1017 of every node
    heartbeat_consumer_s: float = 0.05  # silence after which a node counts as lost
    following_error_window: float | None = None  # joint rad → 0x6065 (None: drive default)
    following_error_timeout_ms: int | None = None  # 0x6066
    tpdo_wait_s: float = 0.5  # threaded buses only: how long feedback() waits for the TPDOs
    # The master's own heartbeat (0x700 + master_node, every master_heartbeat_ms; None: the
    # nodes' heartbeat_ms, 0: none), which every drive consumes (0x1016:1) with the time-out
    # heartbeat_consumer_s: a master that dies makes the drives stop on their own.
    master_node: int = 0x7F
    master_heartbeat_ms: int | None = None
    # True: every SDO transfer through canopen's SdoClient (the reference path), also on the
    # lock-step bus, where expedited ones otherwise go the lean way (master/lean_sdo.py)
    sdo_reference: bool = False


@dataclass(frozen=True)
class CycleFeedback:
    """What the drives reported at one SYNC: ``time`` s (master clock), joint ``q`` (n,) rad,
    ``qd`` (n,) rad/s (velocity actual in torque mode, a position difference in position mode),
    ``tau`` (n,) N·m torque actual (zeros when not mapped), power ``states``; ``complete`` is
    False when a TPDO was missing (its axis keeps the previous value)."""

    time: float
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    states: tuple[State402 | None, ...]
    complete: bool

    @property
    def joint(self) -> JointFeedback:
        """The measured state as the servo laws take it."""
        return JointFeedback(self.q, self.qd)
