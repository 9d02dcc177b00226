"""Errors of the servo layer (under the package root :class:`ControllerError`)."""

from vrc.controller.errors import ControllerError


class ServoError(ControllerError):
    """A servo law or simulation was configured wrongly; the message says which value."""
