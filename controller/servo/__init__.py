"""Servo layer: the control laws of DESIGN.md (the four joint-space laws here; seed 000's
Cartesian, hybrid and parallel laws in ``cartesian``, ``hybrid``, ``parallel``, built through
:func:`make_law` as well), delay compensation, reference trajectories and error figures."""

from vrc.controller.servo.delay import predict_state
from vrc.controller.servo.errors import ServoError
from vrc.controller.servo.laws import (
    JOINT_LAWS,
    ComputedTorqueLaw,
    ControlLaw,
    DecentralizedLaw,
    FeedforwardLaw,
    FrictionCompensation,
    JointFeedback,
    JointReference,
    PdGravityLaw,
    ServoCommand,
    ServoLaw,
    SetpointKind,
    make_law,
)
from vrc.controller.servo.metrics import ErrorStats
from vrc.controller.servo.model import ServoModel
from vrc.controller.servo.reference import CycloidTrajectory, exercise_trajectory

__all__ = [
    "JOINT_LAWS",
    "ComputedTorqueLaw",
    "ControlLaw",
    "CycloidTrajectory",
    "DecentralizedLaw",
    "ErrorStats",
    "FeedforwardLaw",
    "FrictionCompensation",
    "JointFeedback",
    "JointReference",
    "PdGravityLaw",
    "ServoCommand",
    "ServoError",
    "ServoLaw",
    "ServoModel",
    "SetpointKind",
    "exercise_trajectory",
    "make_law",
    "predict_state",
]
