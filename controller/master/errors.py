"""Errors of the CANopen master (under the package root :class:`ControllerError`)."""

from vrc.controller.errors import ControllerError


class MasterError(ControllerError):
    """The bus could not be brought up or configured; the message names the node and object."""


class BootError(MasterError):
    """A node did not answer (no boot-up, no heartbeat, SDO timeout) during start-up."""


class ConfigurationError(MasterError):
    """An SDO write of the configuration was refused (the abort code is in the message)."""
