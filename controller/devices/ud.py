"""``UD:`` paths: a folder of the host stands for the controller's user disk."""

from __future__ import annotations

from pathlib import Path

from vrc.interpreter.device_codes import FlStatus
from vrc.interpreter.ports import DeviceError

__all__ = ["resolve"]


def resolve(root: Path, name: str) -> Path:
    """The host path of ``'UD:dir\\file.ext'`` (``\\`` or ``/`` separators, case kept).

    Raises DeviceError(ACCESS) for a path outside ``root`` (``..``, absolute parts) and for a
    device other than ``UD:``.
    """
    device, sep, rest = name.partition(":")
    if not sep or device.upper() != "UD":
        raise DeviceError(FlStatus.ACCESS, f"{name!r} is not on the UD: device")
    parts = [p for p in rest.replace("\\", "/").split("/") if p not in ("", ".")]
    if not parts:
        raise DeviceError(FlStatus.ACCESS, f"{name!r} names no file")
    base = root.resolve()
    path = base.joinpath(*parts).resolve()
    if path != base and base not in path.parents:
        raise DeviceError(FlStatus.ACCESS, f"{name!r} is outside the UD: folder")
    return path
