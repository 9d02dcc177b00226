"""PDL2 configuration strings: ``S`` shoulder, ``E`` elbow, ``W`` wrist flip, turn flags.

Conventions used by vrc (all flags are clear at the zero pose of the built-in robots):

- ``S``: the wrist centre lies behind axis 1 (its projection on the arm's plane direction
  (cos θ1, sin θ1) is negative);
- ``E``: the elbow angle β of the shoulder–elbow–wrist triangle is negative (sin β < 0);
  for a planar 2R arm β = θ2;
- ``W``: the wrist is flipped (sin θ5 < 0);
- ``T1:n``, ``T2:n``, ``T3:n``: turn counts of axes 4, 6 and 3: a joint value q is
  ``q0 + 2π·n`` with q0 in [−π, π).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from vrc.controller.errors import ControllerError

__all__ = ["TURN_AXES", "Config", "format_config", "parse_config", "turn_of"]

#: turn flag → zero-based joint index
TURN_AXES: dict[str, int] = {"T1": 3, "T2": 5, "T3": 2}

_TOKEN = re.compile(r"^(S|E|W)$|^(T[123]):\s*([+-]?\d+)$", re.IGNORECASE)


@dataclass(frozen=True)
class Config:
    """A parsed configuration; a flag or turn that is None means "don't care"."""

    shoulder: bool | None = None
    elbow: bool | None = None
    wrist: bool | None = None
    turns: dict[int, int] = field(default_factory=dict)  # joint index → turn count


def turn_of(q: float) -> int:
    """Turn count n of a joint value q (rad): q = q0 + 2π·n with q0 in [−π, π)."""
    return math.floor((q + math.pi) / (2.0 * math.pi))


def parse_config(text: str | None, care: bool = True) -> Config:
    """Parse a PDL2 configuration string such as ``'S E W T1:-1'``.

    An empty string or None means "any configuration". A flag not present in a non-empty string
    means that flag is clear. With ``care=False`` the S/E/W flags are ignored (``$CNFG_CARE``).
    """
    if text is None or not text.strip():
        return Config()
    flags = {"S": False, "E": False, "W": False}
    turns: dict[int, int] = {}
    for token in re.split(r"\s+|,", text.strip()):
        if not token:
            continue
        m = _TOKEN.match(token)
        if m is None:
            raise ControllerError(f"bad configuration flag {token!r} in {text!r}")
        if m.group(1):
            flags[m.group(1).upper()] = True
        else:
            turns[TURN_AXES[m.group(2).upper()]] = int(m.group(3))
    if not care:
        return Config(turns=turns)
    return Config(flags["S"], flags["E"], flags["W"], turns)


def format_config(shoulder: bool, elbow: bool, wrist: bool, turns: dict[int, int]) -> str:
    """The canonical string: flags in S E W order, then non-zero turn flags T1 T2 T3."""
    parts = [name for name, on in (("S", shoulder), ("E", elbow), ("W", wrist)) if on]
    for name, index in TURN_AXES.items():
        n = turns.get(index, 0)
        if n:
            parts.append(f"{name}:{n}")
    return " ".join(parts)
