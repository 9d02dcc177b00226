"""The controller side of the interpreter's device port: ``UD:`` files in a host folder and
``NETT:`` TCP sockets on loopback (or ``--bind``), non-blocking, polled on interpreter ticks.

:class:`HostDevices` implements :class:`vrc.interpreter.ports.DevicePort`; nothing here runs in
the servo loop.
"""

from vrc.controller.devices.host import HostDevices

__all__ = ["HostDevices"]
