"""Shared helpers: load golden programs and run them against the fakes on a virtual clock."""

from __future__ import annotations

from pathlib import Path

from pdl_fakes import Clock, FakeArm, FakeIo
from vrc.interpreter.api import read_source
from vrc.interpreter.parser import parse
from vrc.interpreter.runtime import Runtime

GOLDEN = Path(__file__).parent / "golden"


class Rig:
    """A runtime with a fake arm and I/O sharing one virtual clock."""

    def __init__(self, *names: str, move_time: float = 0.5):
        self.clock = Clock()
        self.arm = FakeArm(self.clock, move_time=move_time)
        self.io = FakeIo(self.clock)
        self.rt = Runtime(self.arm, self.io)
        for name in names:
            self.rt.load(parse(read_source(GOLDEN / f"{name}.pdl"), f"{name}.pdl"))

    def run(self, until: float, dt: float = 0.01, events=None) -> None:
        """Step from the present time to ``until`` s; ``events`` maps a step index to a callback."""
        k = 0
        t0 = self.clock.now
        while self.clock.now < until - 1e-9:
            k += 1
            self.clock.now = t0 + k * dt
            if events and k in events:
                events[k](self)
            self.rt.step(self.clock.now)

    @property
    def console(self) -> str:
        return "".join(self.rt.console)
