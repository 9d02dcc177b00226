"""The quiet ticks of a fused busy loop (interpreter/spin.py): a driver that skips the ticks
``Runtime.spin_until`` / ``quiet_until`` call quiet and applies them with ``Runtime.skip_ticks``
against the runtime stepped at every tick (the reference, which the control unit ran before).

Random programs of polling loops (WHILE and REPEAT; monotone and non-monotone conditions on the
clock, conditions that divide by zero at some tick, counters started near the integer limits so
that they overflow mid-run, empty bodies), beside a second program that spins too, DELAYs or
has a WHEN enabled, at several budgets and tick periods (2.5 ms ticks put ``$TIMER`` readings on
the rounding half): at every tick the skipping driver steps, every variable of both programs,
their lines, the console and the error (message, line, column) must be the reference's at that
tick, and the skipping driver must have stepped only where the loops could act."""

from __future__ import annotations

import random

import pytest
from pdl_fakes import Clock, FakeArm, FakeIo
from vrc.interpreter import spin
from vrc.interpreter.errors import PdlRuntimeError
from vrc.interpreter.parser import parse
from vrc.interpreter.runtime import Runtime

INT_MAX = 2**31 - 1
INT_MIN = -(2**31)


def _runtime(texts: list[str], budget: int) -> Runtime:
    clock = Clock()
    rt = Runtime(FakeArm(clock), FakeIo(clock), budget=budget)
    for i, text in enumerate(texts):
        rt.load(parse(text, f"p{i}.pdl"))
    for name in rt.compiled:
        rt.activate(name)
    return rt


def _row(rt: Runtime, error) -> tuple:
    cells = tuple((name, key, repr(cell.v)) for name, compiled in rt.compiled.items()
                  for key, cell in compiled.cells.items())
    lines = tuple(rt.current_line(name) for name in rt.compiled)
    return cells, lines, "".join(rt.console), error, rt.idle


def _step(rt: Runtime, t: float):
    try:
        rt.step(t)
    except PdlRuntimeError as exc:
        return exc.message, exc.span.line, exc.span.col
    return None


def _reference(texts, budget, period, ticks) -> list:
    rt = _runtime(texts, budget)
    rows = []
    for i in range(ticks):
        rows.append(_row(rt, _step(rt, i * period)))
        if rt.idle:
            break
    return rows


def _skipping(texts, budget, period, ticks, ahead=40) -> dict[int, tuple]:
    """The rows at the ticks the skipping driver steps (tick index -> row): after each step, the
    ticks before the runtime's horizon (as the control unit takes them: more than 1 µs before
    it) within ``ahead`` ticks are skipped and applied; the last tick is always stepped."""
    rt = _runtime(texts, budget)
    rows = {}
    i = 0
    while i < ticks:
        rows[i] = _row(rt, _step(rt, i * period))
        if rt.idle:
            break
        stop = min(i + 1 + ahead, ticks - 1)
        coming = [j * period for j in range(i + 1, stop)]
        end = stop * period
        wake = rt.quiet_until()
        if wake is None:
            wake = rt.spin_until(lambda coming=coming, end=end: (coming, end))
        skipped = [t for t in coming if wake is not None and t < wake - 1e-6]
        assert rt.skip_ticks(skipped) == len(skipped)  # (the same ticks it looked ahead at)
        i += len(skipped) + 1
    return rows


class _Gen:
    def __init__(self, rng: random.Random):
        self.rng = rng

    def cond(self) -> str:
        r = self.rng.random()
        rel = self.rng.choice(("<", "<=", ">", ">=", "=", "<>"))
        if r < 0.25:
            return f"$TIMER[1] {rel} {self.rng.choice((5, 37, 120, 455, 900))}"
        if r < 0.45:  # comes and goes: no monotony to rely on
            p = self.rng.choice((7, 30, 100, 250))
            return f"($TIMER[1] MOD {p}) {rel} {self.rng.randrange(p)}"
        if r < 0.55:
            return f"(($TIMER[1] DIV 45) MOD 3) {rel} 1"
        if r < 0.65:  # a division by zero when a tick reads 370 ms
            return f"(1000 DIV ($TIMER[1] - 370)) {rel} 0"
        if r < 0.75:  # a variable the body does not write, and a timer never set
            return f"(lim > {self.rng.choice((0, 5))}) AND ($TIMER[2] {rel} 640)"
        if r < 0.85:
            return "($TIMER[1] > 200) OR ($TIMER[1] MOD 90 < 60)"
        return f"($TIMER[1] * {self.rng.choice((1, 3))} + lim) {rel} 777"

    def body(self) -> list[str]:
        if self.rng.random() < 0.1:
            return []
        names = self.rng.sample(("n", "m", "k"), self.rng.randint(1, 3))
        out = []
        for v in names:
            k = self.rng.choice((1, 1, 2, 3, 1000, 100000))
            out.append(f"    {v} := {v} {self.rng.choice('+-')} {k}")
        return out

    def loop(self) -> list[str]:
        if self.rng.random() < 0.65:
            return [f"  WHILE {self.cond()} DO", *self.body(), "  ENDWHILE"]
        return ["  REPEAT", *self.body(), f"  UNTIL {self.cond()}"]

    def start(self) -> str:
        return str(self.rng.choice((0, 7, INT_MAX - 30000, INT_MIN + 30000, INT_MAX - 3)))


def _main(rng: random.Random) -> str:
    g = _Gen(rng)
    lines = ["PROGRAM main", "VAR n, m, k, lim : INTEGER", "BEGIN"]
    for name in ("n", "m", "k"):
        if rng.random() < 0.95:  # sometimes left uninitialized: reported at the same tick
            lines.append(f"  {name} := {g.start()}")
    lines += [f"  lim := {rng.choice((1, 9))}", "  $TIMER[1] := 0"]
    for _ in range(rng.randint(1, 3)):
        lines += g.loop()
        lines.append("  WRITE LUN_CRT (n, ' ', m, ' ', k, ' ', $TIMER[1], NL)")
        if rng.random() < 0.3:
            lines.append(f"  DELAY {rng.choice((20, 55))}")
    lines.append("END main")
    return "\n".join(lines) + "\n"


OTHERS = {
    "spins": """PROGRAM other
VAR c : INTEGER
BEGIN
  c := {start}
  $TIMER[3] := 0
  WHILE $TIMER[3] < {ms} DO
    c := c + 7
  ENDWHILE
  WRITE LUN_CRT ('other ', c, NL)
END other
""",
    "delays": """PROGRAM other
VAR c : INTEGER
BEGIN
  c := 0
  WHILE c < 6 DO
    DELAY {ms_small}
    c := c + 1
    WRITE LUN_CRT ('tick ', c, NL)
  ENDWHILE
END other
""",
    "when": """PROGRAM other
VAR c, w : INTEGER
BEGIN
  c := 0
  w := 0
  CONDITION[1] :
    WHEN $TIMER[4] > 300 DO
      w := w + 1
  ENDCONDITION
  $TIMER[4] := 0
  ENABLE CONDITION[1]
  DELAY 500
END other
""",
}


def _case(seed: int):
    rng = random.Random(seed)
    texts = [_main(rng)]
    other = rng.choice((None, None, "spins", "delays", "when"))
    if other is not None:
        texts.append(OTHERS[other].format(start=rng.choice((0, INT_MAX - 200000)),
                                          ms=rng.choice((150, 610)),
                                          ms_small=rng.choice((30, 130))))
    budget = rng.choice((1, 7, 500, 4999))
    period = rng.choice((0.01, 0.01, 0.0025))
    return texts, budget, period, other


@pytest.mark.parametrize("seed", range(150))
def test_skipping_a_busy_loops_quiet_ticks_leaves_every_tick_as_stepping_it(seed):
    texts, budget, period, _other = _case(seed)
    ticks = round(2.0 / period)
    reference = _reference(texts, budget, period, ticks)
    skipped = _skipping(texts, budget, period, ticks)
    assert max(skipped) == len(reference) - 1, texts  # it ends (or stops) at the same tick
    for i, row in skipped.items():
        assert row == reference[i], (i, texts)


POLL = """PROGRAM main
VAR n, m, k, lim : INTEGER
BEGIN
  n := {start}
  $TIMER[1] := 0
  WHILE $TIMER[1] < 1000 DO
    n := n + 1
  ENDWHILE
END main
"""


def test_the_polling_loop_is_stepped_only_where_it_can_act():
    """The mechanism: the polling program steps at its start, once per look-ahead (40 ticks)
    and at the tick its condition turns false (101 ticks stepped one by one in the reference);
    it counts 500 iterations in each of the 100 slices before, skipped or not."""
    text = POLL.format(start=0)
    reference = _reference([text], 500, 0.01, 200)
    skipped = _skipping([text], 500, 0.01, 200, ahead=40)
    assert len(reference) == 101  # ticks 0..100: the tick at 1.0 s reads 1000 ms, the loop ends
    assert sorted(skipped) == [0, 41, 82, 100]
    assert skipped[100] == reference[100]
    assert ("MAIN", "N", repr(100 * 500)) in reference[100][0]


def test_a_counter_overflows_at_the_tick_and_iteration_it_does_tick_by_tick():
    """Started 30 000 below the limit at 500 iterations a tick, the counter reaches it after the
    60th slice: the 61st tick is stepped and fails where the reference fails, the counter at
    the limit."""
    text = POLL.format(start=INT_MAX - 30_000)
    reference = _reference([text], 500, 0.01, 200)
    skipped = _skipping([text], 500, 0.01, 200, ahead=100)
    assert len(reference) == 61
    assert reference[60][3] == ("integer overflow", 7, 10)
    assert ("MAIN", "N", repr(INT_MAX)) in reference[60][0]
    assert sorted(skipped) == [0, 60]
    assert skipped[60] == reference[60]


def test_skipping_off_steps_every_tick(monkeypatch):
    """``spin.SKIP`` False: the runtime calls no loop quiet (the reference of the unit tests)."""
    monkeypatch.setattr(spin, "SKIP", False)
    skipped = _skipping([POLL.format(start=0)], 500, 0.01, 200)
    assert len(skipped) == 101


def test_a_single_stepped_program_is_not_skipped():
    """Single-step mode: each step runs one statement, so the loop is no spin to skip."""
    rt = _runtime([POLL.format(start=0)], 500)
    rt.set_single_step("main", True)
    for i in range(10):
        rt.step(i * 0.01)
    assert rt.spin_until(lambda: ([0.1, 0.11], 0.12)) is None
    rt.set_single_step("main", False)
    rt.step(0.1)
    assert rt.spin_until(lambda: ([0.11, 0.12], 0.13)) == 0.13


ROUTINE = """PROGRAM main
VAR n, m, k, lim : INTEGER
ROUTINE count(ms : INTEGER) : INTEGER
VAR c : INTEGER
BEGIN
  c := 0
  $TIMER[1] := 0
  WHILE $TIMER[1] < ms DO
    c := c + 1
  ENDWHILE
  RETURN(c)
END count
BEGIN
  n := count(250)
  m := count(130)
  WRITE LUN_CRT (n, ' ', m, NL)
END main
"""


def test_a_routine_spinning_on_its_local_counter_and_parameter():
    """The loop's frame is the routine's: its local counter advances, its parameter bounds it."""
    reference = _reference([ROUTINE], 500, 0.01, 100)
    skipped = _skipping([ROUTINE], 500, 0.01, 100)
    assert reference[-1][2] == "12500 6500\n"
    assert len(skipped) <= 6
    for i, row in skipped.items():
        assert row == reference[i]
