"""What `vrc drives` is asked to do and what it reports: options, fault injections, node IDs,
the end-of-session summary (records crossing the CLI boundary; parsing raises ValueError
naming the value)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from pathlib import Path

from vrc.drives.cia402 import EmcyCode
from vrc.drives.supervision import SYNC_TIMEOUT_FACTOR

__all__ = ["ClockMode", "DriveInjection", "InjectKind", "ServeOptions", "ServeSummary",
           "parse_injection", "parse_nodes"]


class ClockMode(Enum):
    """What drives the drives' clock (`vrc drives --clock`)."""

    WALL = "wall"  # the wall clock (real time; slips when the host cannot keep up)
    SYNC = "sync"  # one cycle period per SYNC; the wall clock while no SYNC comes


class InjectKind(Enum):
    """Faults `vrc drives --inject` provokes, for testing a master."""

    DRIVE = "drive"  # the drive faults with an EMCY code (default 0x4310 motor temperature)
    HEARTBEAT = "heartbeat"  # the node stops producing its heartbeat
    TPDO = "tpdo"  # the node's next TPDO1 is lost
    NODE = "node"  # the node stops answering altogether (brake closes)


@dataclass(frozen=True)
class DriveInjection:
    """Provoke ``kind`` on node ``node`` at ``at`` s of the drives' clock (``code``: EMCY)."""

    kind: InjectKind
    node: int
    at: float
    code: int = int(EmcyCode.MOTOR_TEMPERATURE)


def parse_injection(text: str) -> DriveInjection:
    """``'drive:3@1.5'``, ``'drive:3@1.5:0x2310'``, ``'heartbeat:2@4'`` → DriveInjection;
    raises ValueError naming the problem."""
    kinds = "|".join(k.value for k in InjectKind)
    try:
        head, tail = text.split("@")
        kind, node = head.split(":")
        at, _, code = tail.partition(":")
        injection = DriveInjection(InjectKind(kind.strip().lower()), int(node), float(at),
                                   int(code, 0) if code else int(EmcyCode.MOTOR_TEMPERATURE))
    except ValueError:
        raise ValueError(f"expected {kinds}:NODE@SECONDS[:EMCY], got {text!r}") from None
    if not 0 <= injection.code <= 0xFFFF or injection.at < 0:
        raise ValueError(f"EMCY code must be 0..0xFFFF and the time ≥ 0, got {text!r}")
    if injection.code != int(EmcyCode.MOTOR_TEMPERATURE) and injection.kind is not InjectKind.DRIVE:
        raise ValueError(f"only a drive fault takes an EMCY code, got {text!r}")
    return injection


def parse_nodes(text: str, dof: int) -> tuple[int, ...]:
    """``'1-6'`` or ``'11,12,13'`` → node IDs, one per joint (``dof`` of them, 1..127)."""
    ids: list[int] = []
    try:
        for part in text.split(","):
            lo, dash, hi = part.strip().partition("-")
            ids += list(range(int(lo), int(hi) + 1)) if dash else [int(lo)]
    except ValueError:
        raise ValueError(f"expected a range such as 1-6 or a list 1,2,3, got {text!r}") from None
    if len(ids) != dof or len(set(ids)) != dof:
        raise ValueError(f"{text!r} gives {len(ids)} node IDs; the robot has {dof} joints")
    bad = [i for i in ids if not 1 <= i <= 127]
    if bad:
        raise ValueError(f"node IDs must be 1..127, got {bad[0]}")
    return tuple(ids)


@dataclass(frozen=True)
class ServeOptions:
    """What `vrc drives` was asked to do (times in s of the drives' clock)."""

    robot: str = "puma560"
    bus: str = "virtual:vrc"
    nodes: str | None = None  # default 1..dof
    eds_out: Path | None = None
    trace: Path | None = None
    can_log: Path | None = None
    until: float | None = None
    inject: tuple[DriveInjection, ...] = ()
    payload_kg: float = 0.0
    inner_rate_hz: float = 4000.0
    sync_loss_periods: float = SYNC_TIMEOUT_FACTOR  # SYNC overdue after this × 0x1006
    clock: ClockMode = ClockMode.WALL
    status: bool = False  # the one-line status display (on a terminal)


@dataclass(frozen=True)
class ServeSummary:
    """How a serving session went: clocks (s), SYNC statistics, overruns, events, end states."""

    simulated_s: float
    wall_s: float
    syncs: int
    sync_rate_hz: float
    sync_jitter_ms: float
    overruns: int
    events: tuple[str, ...]
    states: tuple[str, ...]
    trace_rows: int = 0

    def to_text(self) -> str:
        """The end-of-session report."""
        lines = [f"drives served {self.simulated_s:.3f} s (wall {self.wall_s:.2f} s), "
                 f"{self.syncs} SYNCs, {self.sync_rate_hz:.1f} Hz, jitter "
                 f"{self.sync_jitter_ms:.2f} ms, {self.overruns} overruns"]
        lines += [f"  {e}" for e in self.events]
        lines.append("  end: " + "  ".join(self.states))
        return "\n".join(lines)
