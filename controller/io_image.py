"""The controller's I/O image: PDL2 ports by name and 1-based index.

Implements :class:`interpreter.ports.IoPort`. Outputs written by programs and inputs driven by
the I/O scenario (or forced from the pendant) are recorded as changes with their time, for the
trace and the run summary, and reported to the scenario engine so its rules can react.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from vrc.controller.io_scenario import PortKind, Signal

__all__ = ["IoChange", "IoImage"]

_ANALOG = {"$AIN", "$AOUT"}


@dataclass(frozen=True)
class IoChange:
    """A port that took a new value at time ``t`` (s)."""

    t: float
    signal: str
    value: bool | int

    def __str__(self) -> str:
        v = int(self.value) if isinstance(self.value, bool) else self.value
        return f"{self.signal}={v}"


class IoImage:
    """Port values; unset ports read OFF / 0.

    Args:
        on_change: called ``on_change(signal, value, t)`` after every change.
    """

    def __init__(self, on_change: Callable[[Signal, bool | int, float], None] | None = None):
        self._values: dict[tuple[str, int], bool | int] = {}
        self.changes: list[IoChange] = []
        self.now = 0.0
        self.on_change = on_change

    def read(self, port: str, index: int) -> bool | int:
        key = (port.upper(), int(index))
        default = 0 if key[0] in _ANALOG else False
        return self._values.get(key, default)

    def write(self, port: str, index: int, value: bool | int, t: float | None = None) -> None:
        key = (port.upper(), int(index))
        value = int(value) if key[0] in _ANALOG else bool(value)
        if self.read(*key) == value and key in self._values:
            return
        self._values[key] = value
        when = self.now if t is None else t
        name = f"{key[0]}[{key[1]}]"
        self.changes.append(IoChange(when, name, value))
        if self.on_change is not None:
            self.on_change(Signal(PortKind(key[0][1:]), key[1]), value, when)

    def set_signal(self, signal: Signal, value: bool | int, t: float) -> None:
        """Write through a scenario :class:`Signal`."""
        self.write(f"${signal.kind.value}", signal.index, value, t)

    def changes_since(self, k: int) -> list[IoChange]:
        """Changes recorded after the first ``k``."""
        return self.changes[k:]

    def snapshot(self) -> dict[str, bool | int]:
        """Every port that has been set: ``{'$DIN[1]': True, ...}``."""
        return {f"{p}[{i}]": v for (p, i), v in sorted(self._values.items())}
