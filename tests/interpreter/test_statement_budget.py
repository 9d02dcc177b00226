"""The interpreter's time per step is a budget of loop iterations shared by the running programs:
a busy program runs at its controller's pace, two busy programs each get half, and a program
that waits gives its part to nobody else's cost (it simply does not use it)."""

from __future__ import annotations

from pdl_fakes import Clock, FakeArm, FakeIo
from vrc.interpreter.parser import parse
from vrc.interpreter.runtime import Runtime

BUSY = """PROGRAM {name} NOHOLD
VAR n : INTEGER EXPORTED FROM {name}
BEGIN
  n := 0
  WHILE TRUE DO
    n := n + 1
  ENDWHILE
END {name}
"""


def _rig(budget: int, *names: str) -> tuple[Runtime, Clock]:
    clock = Clock()
    rt = Runtime(FakeArm(clock), FakeIo(clock), budget=budget)
    for name in names:
        rt.load(parse(BUSY.format(name=name), f"{name}.pdl"))
        rt.activate(name)
    return rt, clock


def _count(rt: Runtime, name: str) -> int:
    return rt.exported[(name.upper(), "N")].v


def _steps(rt: Runtime, clock: Clock, k: int, dt: float = 0.01) -> None:
    for _ in range(k):
        clock.now += dt
        rt.step(clock.now)


def test_a_busy_program_runs_its_budget_per_step_and_no_more():
    rt, clock = _rig(500, "busy")
    _steps(rt, clock, 10)
    n = _count(rt, "busy")
    assert 10 * 500 - 500 <= n <= 10 * 500  # the first step also runs the start-up code
    _steps(rt, clock, 10)
    assert _count(rt, "busy") - n == 10 * 500


def test_two_busy_programs_share_the_budget():
    rt, clock = _rig(600, "one", "two")
    _steps(rt, clock, 10)
    a, b = _count(rt, "one"), _count(rt, "two")
    _steps(rt, clock, 10)
    assert _count(rt, "one") - a == 10 * 300
    assert _count(rt, "two") - b == 10 * 300
