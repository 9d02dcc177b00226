"""The fused loop forms (interpreter/compile_loops.py: a condition tested once per slice when the
body cannot change it, counters advanced in closed form, plain-call bodies with IF) against the
general forms, and against PDL2's semantics computed in Python.

The differential test runs random programs of WHILE / REPEAT / FOR loops, IFs, counters and
integer arithmetic (overflow, division by zero, uninitialized variables, single-step mode turned
on and off) compiled both ways, step by step: every variable, the current line, the budget left
and the error (message, line, column) must agree after every step."""

from __future__ import annotations

import random

import pytest
from pdl_fakes import Clock, FakeArm, FakeIo
from vrc.interpreter import compile_loops
from vrc.interpreter.errors import PdlRuntimeError
from vrc.interpreter.parser import parse
from vrc.interpreter.runtime import Runtime

INT_MAX = 2**31 - 1
GLOBALS = ("n", "m", "k")


def _rig(text: str, budget: int, fuse: bool, monkeypatch) -> tuple[Runtime, Clock]:
    monkeypatch.setattr(compile_loops, "FUSE", fuse)
    clock = Clock()
    rt = Runtime(FakeArm(clock), FakeIo(clock), budget=budget)
    rt.load(parse(text, "rnd.pdl"))
    rt.activate("rnd")
    return rt, clock


def _trace(text: str, budget: int, fuse: bool, monkeypatch, steps: int = 60,
           stepping: frozenset = frozenset()) -> list:
    """What is observable after each step: the variables, the line, the slice left, the end."""
    rt, clock = _rig(text, budget, fuse, monkeypatch)
    cells = {name: rt.compiled["RND"].cells[name.upper()] for name in GLOBALS}
    rows = []
    for i in range(steps):
        if i in stepping:
            rt.set_single_step("rnd", not rt.single_step.get("RND", False))
        clock.now += 0.01
        error = None
        try:
            rt.step(clock.now)
        except PdlRuntimeError as exc:
            error = (exc.message, exc.span.line, exc.span.col)
        rows.append((tuple(repr(c.v) for c in cells.values()), rt.current_line(),
                     rt.slice_left, error, "".join(rt.console)))
        if error or rt.idle:
            break
    return rows


# ------------------------------------------------------------------ random programs


class _Gen:
    def __init__(self, rng: random.Random, names: tuple[str, ...]):
        self.rng, self.names = rng, names

    def const(self) -> str:
        r = self.rng.random()
        if r < 0.1:
            return str(self.rng.choice((INT_MAX, INT_MAX - 3, 2**30)))
        return str(self.rng.choice((0, 1, 2, 3, 5, 7, 40, 100, 1000, 65536)))

    def atom(self) -> str:
        return self.rng.choice(self.names) if self.rng.random() < 0.6 else self.const()

    def expr(self, depth: int = 0) -> str:
        if depth > 1 or self.rng.random() < 0.4:
            return self.atom()
        op = self.rng.choice(("+", "-", "*", "DIV", "MOD", "+", "-"))
        return f"({self.expr(depth + 1)} {op} {self.expr(depth + 1)})"

    def cond(self) -> str:
        r = self.rng.random()
        rel = self.rng.choice(("<", "<=", ">", ">=", "=", "<>"))
        if r < 0.3:
            return f"$TIMER[1] {rel} {self.rng.choice((30, 50, 120, 300))}"
        if r < 0.5:
            return f"{self.rng.choice(self.names)} {rel} {self.const()}"
        if r < 0.6:
            return f"({self.expr(1)} MOD 3) = 0"
        if r < 0.7:
            return "TRUE" if self.rng.random() < 0.5 else "FALSE"
        if r < 0.8:
            return f"($TIMER[1] < 80) AND ({self.rng.choice(self.names)} < {self.const()})"
        return f"{self.expr(1)} {rel} {self.expr(1)}"

    def simple(self, indent: str, depth: int) -> list[str]:
        v = self.rng.choice(self.names)
        r = self.rng.random()
        if r < 0.45:
            k = self.rng.choice((1, 1, 2, 3, 1000, 100000))
            return [f"{indent}{v} := {v} {self.rng.choice('+-')} {k}"]
        if r < 0.75 or depth > 1:
            return [f"{indent}{v} := {self.expr()}"]
        lines = [f"{indent}IF {self.cond()} THEN", *self.body(indent + "  ", depth + 1, 2)]
        if self.rng.random() < 0.5:
            lines += [f"{indent}ELSE", *self.body(indent + "  ", depth + 1, 2)]
        return [*lines, f"{indent}ENDIF"]

    def body(self, indent: str, depth: int, most: int = 3) -> list[str]:
        out = []
        for _ in range(self.rng.randint(1, most)):
            out += self.simple(indent, depth)
        return out

    def loop(self, indent: str) -> list[str]:
        r = self.rng.random()
        if r < 0.6:
            return [f"{indent}WHILE {self.cond()} DO", *self.body(indent + "  ", 0),
                    f"{indent}ENDWHILE"]
        if r < 0.8:
            return [f"{indent}REPEAT", *self.body(indent + "  ", 0),
                    f"{indent}UNTIL {self.cond()}"]
        a, b = self.rng.randint(-3, 3), self.rng.choice((5, 40, 300))
        return [f"{indent}FOR i := {a} TO {b} DO", *self.body(indent + "  ", 0),
                f"{indent}ENDFOR"]


def _program(seed: int) -> str:
    rng = random.Random(seed)
    g = _Gen(rng, GLOBALS)
    lines = ["PROGRAM rnd", "VAR n, m, k, i : INTEGER", "ROUTINE r", "VAR a, b : INTEGER",
             "BEGIN", "  a := 1", "  b := 2"]
    lg = _Gen(rng, ("a", "b", "n"))
    lines += lg.loop("  ")
    lines += ["  m := m + a + b", "END r", "BEGIN", "  $TIMER[1] := 0"]
    for name in GLOBALS:
        if rng.random() < 0.9:  # sometimes left uninitialized
            lines.append(f"  {name} := {rng.choice((0, 1, 10, INT_MAX - 50000))}")
    for _ in range(rng.randint(1, 3)):
        lines += g.loop("  ") if rng.random() < 0.8 else ["  r"]
        lines.append("  WRITE LUN_CRT (n, ' ', m, ' ', k, NL)")
    lines.append("END rnd")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("seed", range(120))
def test_random_programs_run_the_same_fused_and_unfused(seed, monkeypatch):
    text = _program(seed)
    rng = random.Random(1000 + seed)
    budget = rng.choice((1, 2, 7, 50, 500))
    stepping = frozenset(rng.sample(range(40), 3)) if rng.random() < 0.3 else frozenset()
    fused = _trace(text, budget, True, monkeypatch, stepping=stepping)
    general = _trace(text, budget, False, monkeypatch, stepping=stepping)
    assert fused == general, text


# ------------------------------------------------------------------ semantics, in Python


POLL = """PROGRAM rnd
VAR n, m, k : INTEGER
BEGIN
  $TIMER[1] := 0
  n := {start}
  WHILE $TIMER[1] < {ms} DO
    n := n + {step}
  ENDWHILE
  m := 1
END rnd
"""


@pytest.mark.parametrize("budget", [1, 3, 500])
def test_the_polling_loop_counts_its_budget_per_tick_until_the_timer_runs_out(budget,
                                                                             monkeypatch):
    rt, clock = _rig(POLL.format(start=5, ms=95, step=3), budget, True, monkeypatch)
    cell = rt.compiled["RND"].cells["N"]
    ticks = 0
    while not rt.idle:
        clock.now += 0.01
        rt.step(clock.now)
        ticks += 1
    # $TIMER[1] cleared at the first tick: it reads 0, 10, ..., 90 ms at the ten ticks that
    # run the loop, each running the whole budget; the eleventh ends it
    assert cell.v == 5 + 3 * 10 * budget
    assert ticks == 11


def test_a_counter_overflows_at_the_iteration_python_arithmetic_says(monkeypatch):
    start, step, budget = INT_MAX - 1000, 7, 50
    text = POLL.format(start=start, ms=100000, step=step)
    rt, clock = _rig(text, budget, True, monkeypatch)
    cell = rt.compiled["RND"].cells["N"]
    with pytest.raises(PdlRuntimeError) as err:
        for _ in range(100):
            clock.now += 0.01
            rt.step(clock.now)
    last = start + step * ((INT_MAX - start) // step)  # the last value in range
    assert cell.v == last
    assert err.value.message == "integer overflow"
    assert (err.value.span.line, err.value.span.col) == (7, 10)  # the `+` of line 7
    # the error came at tick (iterations done) // budget + 1, after the whole earlier ticks
    assert rt.now == pytest.approx(0.01 * (((last - start) // step) // budget + 1))


def test_pdl2_mod_truncates_toward_zero_fused_or_not(monkeypatch):
    text = ("PROGRAM rnd\nVAR n, m, k : INTEGER\nBEGIN\n  n := -7 MOD 3\n  m := 7 MOD -3\n"
            "  k := -7 MOD -3\nEND rnd\n")
    for fuse in (True, False):
        rt, clock = _rig(text, 10, fuse, monkeypatch)
        clock.now = 0.01
        rt.step(clock.now)
        cells = rt.compiled["RND"].cells
        # the remainder of truncating division has the sign of the dividend: a - b * trunc(a/b)
        assert [cells[x].v for x in "NMK"] == [-7 - 3 * int(-7 / 3), 7 + 3 * int(7 / -3),
                                              -7 + 3 * int(-7 / -3)] == [-1, 1, -1]


def test_an_uninitialized_counter_in_a_polling_loop_is_reported_where_the_general_form_does(
        monkeypatch):
    text = POLL.format(start=0, ms=100, step=1).replace("  n := 0\n", "")
    errors = []
    for fuse in (True, False):
        rt, clock = _rig(text, 50, fuse, monkeypatch)
        clock.now = 0.01
        with pytest.raises(PdlRuntimeError) as err:
            rt.step(clock.now)
        errors.append((err.value.message, err.value.span.line, err.value.span.col))
    assert errors[0] == errors[1] == ("variable n is uninitialized", 6, 10)


REPEATS = [
    # polling with REPEAT: the condition after the slice's first iteration decides the rest
    "  $TIMER[1] := 0\n  n := 0\n  REPEAT\n    n := n + 1\n  UNTIL $TIMER[1] >= 95\n",
    # two counters in closed form, one overflowing in the middle of a slice
    "  n := 0\n  m := 2147483000\n  REPEAT\n    n := n + 1\n    m := m + 9\n  UNTIL k > 5\n",
    # an IF in the body: back to back, not in closed form
    "  n := 0\n  m := 0\n  REPEAT\n    n := n + 1\n    IF n MOD 4 = 0 THEN\n      m := m - 1\n"
    "    ENDIF\n  UNTIL $TIMER[1] > 60\n",
    # the condition true at the first iteration
    "  n := 0\n  REPEAT\n    n := n + 1\n  UNTIL TRUE\n",
]


@pytest.mark.parametrize("budget", [1, 3, 50])
@pytest.mark.parametrize("body", REPEATS)
def test_repeat_loops_run_the_same_fused_and_unfused(body, budget, monkeypatch):
    text = f"PROGRAM rnd\nVAR n, m, k, i : INTEGER\nBEGIN\n  k := 0\n{body}END rnd\n"
    fused = _trace(text, budget, True, monkeypatch, steps=200)
    assert fused == _trace(text, budget, False, monkeypatch, steps=200)
    if body is REPEATS[0]:  # 10 ticks run the loop (the timer reads 0..90), budget each, + 1
        assert fused[-1][0][0] == repr(10 * budget + 1)
