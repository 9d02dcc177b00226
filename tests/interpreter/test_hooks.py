"""Runtime hooks for the control unit and the pendant: current_line, single-step mode and
statements typed on the pendant (execute_statement), against the fake arm and I/O."""

from __future__ import annotations

import pytest
from pdl_fakes import Clock, FakeArm, FakeIo
from vrc.interpreter.errors import PdlCheckError, PdlRuntimeError, PdlSyntaxError
from vrc.interpreter.parser import parse
from vrc.interpreter.ports import Interpolation
from vrc.interpreter.runtime import Runtime
from vrc.interpreter.values import Position

HK = """PROGRAM hk
VAR home : POSITION
  n : INTEGER
BEGIN
  n := 1
  n := n + 1
  DELAY 100
  n := n * 10
  MOVE TO home
  WRITE LUN_CRT ('n=', n, NL)
END hk
"""
OTHER = "PROGRAM other\nBEGIN\n  WAIT FOR $DIN[5]\nEND other\n"
HOME = Position(450.0, -150.0, 800.0, 0.0, 180.0, 0.0, "")


class Rig:
    def __init__(self):
        self.clock = Clock()
        self.arm = FakeArm(self.clock, move_time=0.5)
        self.io = FakeIo(self.clock)
        self.rt = Runtime(self.arm, self.io)
        self.rt.load(parse(HK, "hk.pdl"))
        self.rt.load(parse(OTHER, "other.pdl"))
        self.rt.compiled["HK"].cells["HOME"].v = HOME

    def tick(self, n: int = 1, dt: float = 0.01) -> None:
        for _ in range(n):
            self.clock.now = round(self.clock.now + dt, 9)
            self.rt.step(self.clock.now)

    @property
    def n(self):
        return self.rt.compiled["HK"].cells["N"].v


def test_current_line_follows_the_waiting_statement():
    rig = Rig()
    assert rig.rt.current_line() == 0 and rig.rt.current_line("hk") == 0  # nothing active
    rig.rt.activate("hk")
    rig.tick()
    assert rig.rt.current_line("hk") == 7  # DELAY 100 (lines 5, 6 ran in the same step)
    assert rig.n == 2
    rig.tick(10)  # 0.11 s: the delay is over, the MOVE waits for its termination
    assert rig.rt.current_line("HK") == 9 and rig.n == 20
    rig.rt.activate("other")
    rig.tick()
    assert rig.rt.current_line("other") == 3  # WAIT FOR
    assert rig.rt.current_line() == 9  # the first active program
    rig.tick(60)
    assert rig.rt.console == ["n=20\n"]
    assert rig.rt.current_line("hk") == 0  # ended
    assert rig.rt.current_line() == 3  # now "other" is the first active one
    assert rig.rt.current_line("nosuch") == 0


def test_single_step_executes_one_statement_per_step():
    rig = Rig()
    rig.rt.set_single_step("hk", True)  # before activation: applies when it starts
    rig.rt.activate("hk")
    seen = []
    for _ in range(3):
        rig.tick()
        seen.append((rig.rt.current_line("hk"), rig.n))
    assert seen[0] == (5, 1) and seen[1] == (6, 2)
    assert seen[2][0] == 7  # DELAY started ...
    rig.tick(5)
    assert (rig.rt.current_line("hk"), rig.n) == (7, 2)  # ... and still waits (50 ms < 100)
    rig.tick(6)  # the delay ends within these steps; its completion is that step's statement
    assert rig.rt.current_line("hk") == 8 and rig.n == 20
    rig.tick()
    assert rig.rt.current_line("hk") == 9 and len(rig.arm.requests) == 1
    rig.rt.set_single_step("hk", False)
    rig.tick(60)
    assert rig.rt.console == ["n=20\n"] and not rig.rt.is_active("hk")


def test_single_step_counts_statements_inside_loops_and_routines():
    src = ("PROGRAM lp\nVAR i, s : INTEGER\nROUTINE add(k : INTEGER)\nBEGIN\n  s := s + k\n"
           "END add\nBEGIN\n  s := 0\n  FOR i := 1 TO 3 DO\n    add(i)\n  ENDFOR\nEND lp\n")
    clock = Clock()
    rt = Runtime(FakeArm(clock), FakeIo(clock))
    rt.load(parse(src, "lp.pdl"))
    rt.set_single_step("lp", True)
    rt.activate("lp")
    lines, sums = [], []
    for k in range(1, 20):
        rt.step(k * 0.01)
        lines.append(rt.current_line("lp"))
        sums.append(rt.compiled["LP"].cells["S"].v)
        if not rt.is_active("lp"):
            break
    # s := 0, FOR, then per iteration the call and the routine's statement; the last step
    # runs the third s := s + k and the program ends (line 0)
    assert lines == [8, 9, 10, 5, 10, 5, 10, 0]
    assert sums == [0, 0, 0, 1, 1, 3, 3, 6]


def test_execute_statement_move_waits_for_the_motion():
    rig = Rig()
    h = rig.rt.execute_statement("MOVE LINEAR TO home", "hk")
    assert not h.done and h.error is None
    rig.tick()
    assert [r.interpolation for r in rig.arm.requests] == [Interpolation.LINEAR]
    assert rig.arm.requests[0].target == HOME and rig.arm.requests[0].program == "hk"
    rig.tick(40)
    assert not h.done  # 0.41 s < 0.5 s of motion
    rig.tick(10)
    assert h.done and h.error is None


def test_execute_statement_port_write_and_console():
    rig = Rig()
    h1 = rig.rt.execute_statement("$DOUT[3] := ON", "hk")
    h2 = rig.rt.execute_statement("WRITE LUN_CRT ('x', NL)", "hk")
    h3 = rig.rt.execute_statement("n := 4 * 5", "HK")
    rig.tick()
    assert h1.done and h2.done and h3.done
    assert [t[1:] for t in rig.io.trace] == [("$DOUT", 3, True)]
    assert rig.rt.console == ["x\n"]
    assert rig.n == 20  # the program's variables are those of the typed statement


def test_execute_statement_errors_render_against_the_typed_text():
    rig = Rig()
    h = rig.rt.execute_statement("MOVE LINEAR TO", "hk")
    assert h.done and isinstance(h.error, PdlSyntaxError)
    assert h.render().startswith("<pendant>:1:")
    h = rig.rt.execute_statement("n := nothing + 1", "hk")
    assert isinstance(h.error, PdlCheckError)
    assert h.render().splitlines() == [
        "<pendant>:1:6: error: undeclared name nothing", "  n := nothing + 1", "       ^^^^^^^"]
    h = rig.rt.execute_statement("n := 'text'", "hk")
    assert h.error.message == "cannot assign STRING to INTEGER"
    h = rig.rt.execute_statement("n := 1", "nosuch")
    assert h.done and "not loaded" in h.error.message
    h = rig.rt.execute_statement("n := 5 DIV (n - n)", "hk")  # n uninitialized at run time
    rig.tick()  # a typed statement's run-time error does not escape step()
    assert h.done and isinstance(h.error, PdlRuntimeError)
    assert h.render().startswith("<pendant>:1:13: error: variable n is uninitialized")


@pytest.mark.parametrize("text", ["", "   ", "END hk", "BEGIN", "\x00\xff"])
def test_execute_statement_garbage_never_raises(text):
    rig = Rig()
    h = rig.rt.execute_statement(text, "hk")
    assert h.done and h.error is not None
    assert h.render().startswith("<pendant>:")


def test_condition_routines_do_not_move_the_current_line():
    src = """PROGRAM cw
VAR p : POSITION
  hits : INTEGER
ROUTINE ready : BOOLEAN
BEGIN
  RETURN($DIN[4])
END ready
ROUTINE count_hit
BEGIN
  hits := hits + 1
END count_hit
BEGIN
  hits := 0
  p := POS(0, 0, 500, 0, 90, 0, '')
  CONDITION[1] NODISABLE :
    WHEN ready DO
      count_hit
  ENDCONDITION
  ENABLE CONDITION[1]
  MOVE TO p
END cw
"""
    clock = Clock()
    io = FakeIo(clock)
    rt = Runtime(FakeArm(clock, move_time=0.5), io)
    rt.load(parse(src, "cw.pdl"))
    rt.activate("cw")
    rt.step(0.01)
    assert rt.current_line("cw") == 20  # waiting at the MOVE; the WHEN calls ready each scan
    io.set_input("$DIN", 4, True)
    rt.step(0.02)  # the handler fires and its routine runs before the MOVE goes on waiting
    assert rt.compiled["CW"].cells["HITS"].v == 1
    assert rt.current_line("cw") == 20


def test_loops_in_condition_actions_run():
    src = """PROGRAM la
VAR i, s : INTEGER
BEGIN
  s := 0
  CONDITION[1] :
    WHEN $DIN[1] DO
      FOR i := 1 TO 4 DO
        s := s + i
      ENDFOR
  ENDCONDITION
  ENABLE CONDITION[1]
  WAIT FOR s > 0
  WRITE LUN_CRT ('s=', s, NL)
END la
"""
    clock = Clock()
    io = FakeIo(clock)
    rt = Runtime(FakeArm(clock), io)
    rt.load(parse(src, "la.pdl"))
    rt.activate("la")
    rt.step(0.01)
    io.set_input("$DIN", 1, True)
    rt.step(0.02)
    rt.step(0.03)
    assert rt.console == ["s=10\n"]
