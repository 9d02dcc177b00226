"""Several programs in one runtime, in lock-step: SYS_CALL('ML') loading from UD:, EXPORTED FROM
routines and data, motion variables per program, an error in one program while the others go
on, ERR_TRAP_ON and WHEN ERRORNUM.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from vrc.controller.devices import HostDevices
from vrc.interpreter.api import check_source
from vrc.interpreter.device_codes import FlStatus
from vrc.interpreter.runtime import Runtime

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "interpreter"))
from pdl_fakes import Clock, FakeArm, FakeIo

MAIN = """PROGRAM main NOHOLD
VAR hits : INTEGER (0) EXPORTED FROM main
  n : INTEGER
ROUTINE bump(k : INTEGER) : INTEGER EXPORTED FROM lib
BEGIN
  CONDITION[1] NODISABLE:
    WHEN ERRORNUM 39990 DO
      hits := hits + 1
  ENDCONDITION
  ENABLE CONDITION[1]
  SYS_CALL('ML', 'UD:\\\\progs\\\\lib.cod')
  SYS_CALL('ML', 'UD:\\\\progs\\\\mover.cod')
  n := bump(41)
  ACTIVATE mover
  ACTIVATE crasher
  DELAY 1000
  WRITE LUN_CRT ('n=', n, ' hits=', hits, NL)
END main
"""

LIB = """PROGRAM lib NOHOLD
VAR hits : INTEGER EXPORTED FROM main
ROUTINE bump(k : INTEGER) : INTEGER EXPORTED FROM lib
ROUTINE bump(k : INTEGER) : INTEGER
BEGIN
  hits := hits + 100
  RETURN(k + 1)
END bump
BEGIN
END lib
"""

MOVER = """PROGRAM mover
VAR p : POSITION
BEGIN
  $LIN_SPD := 0.25
  p := POS(100, 0, 0, 0, 0, 0, '')
  MOVE LINEAR TO p
END mover
"""

CRASHER = """PROGRAM crasher NOHOLD
VAR i, lun : INTEGER
  a : ARRAY[2] OF INTEGER
BEGIN
  OPEN FILE lun ('UD:progs\\\\empty.bin', 'r'), WITH $FL_BINARY = TRUE, ENDOPEN
  ERR_TRAP_ON(39961)
  READ lun (i::4)
  ERR_POST(39990, 'posted by crasher', 4)
  a[3] := 1
END crasher
"""


def test_programs_loaded_by_sys_call_share_routines_data_and_keep_their_own_motion_vars(
        tmp_path):
    (tmp_path / "progs").mkdir()
    (tmp_path / "progs" / "lib.pdl").write_text(LIB)
    (tmp_path / "progs" / "mover.pdl").write_text(MOVER)
    (tmp_path / "progs" / "empty.bin").write_bytes(b"")
    clock = Clock()
    arm = FakeArm(clock)
    rt = Runtime(arm, FakeIo(clock), devices=HostDevices(tmp_path))
    reported = []
    rt.on_error = reported.append
    for text, name in ((MAIN, "main.pdl"), (CRASHER, "crasher.pdl")):
        program, diags = check_source(text, name, ("LIB", "MOVER", "CRASHER", "MAIN"))
        assert program is not None, diags
        rt.load(program)
    rt.activate("main")
    for k in range(300):
        clock.now = k * 0.01
        rt.step(clock.now)
    # bump ran in lib's body (hits + 100) and returned 42; ERRORNUM saw the posted 39990
    assert "n=42 hits=101" in "".join(rt.console)
    # mover's $LIN_SPD is its own: main's stays at the default
    (req,) = arm.requests
    assert req.vars.lin_spd == 0.25
    assert rt.running["MAIN"].sv["$LIN_SPD"] == 1.0
    # crasher: the trapped READ at end of file set $ERROR and $FL_STS, then an index error
    # stopped it alone, reported
    crasher = rt.running["CRASHER"]
    assert crasher.done and crasher.sv["$ERROR"] == 39961
    assert crasher.sv["$FL_STS"] == FlStatus.EOF
    assert len(reported) == 1 and reported[0].span.line == 9
    assert "index 3 out of range 1..2" in reported[0].message
    assert rt.running["MAIN"].done and rt.running["MAIN"].error is None


WAITING_FUNCTIONS = """PROGRAM waits NOHOLD
VAR n, k : INTEGER
  log : STRING[80]
ROUTINE slow(x : INTEGER) : INTEGER
BEGIN
  DELAY 100
  RETURN(x * 2)
END slow
ROUTINE ready : BOOLEAN
BEGIN
  DELAY 50
  RETURN(TRUE)
END ready
ROUTINE via : INTEGER
BEGIN
  RETURN(slow(3))
END via
BEGIN
  log := ''
  IF ready THEN
    log := STR_CAT(log, 'if ')
  ENDIF
  SELECT slow(2) OF
    CASE (4):
      log := STR_CAT(log, 'select ')
  ENDSELECT
  n := slow(1) + slow(10)
  k := 0
  WHILE slow(k) < 4 DO
    k := k + 1
  ENDWHILE
  WRITE LUN_CRT (log, n, ' ', k, ' ', via, NL)
END waits
"""


def test_functions_that_wait_can_be_called_inside_expressions(tmp_path):
    rt = _runtime_of(tmp_path, WAITING_FUNCTIONS)
    rt.activate("waits")
    t = 0.0
    while not rt.idle and t < 5.0:
        rt.step(t)
        t += 0.01
    assert "".join(rt.console) == "if select 22 2 6\n"
    # every DELAY of every call took its time: ready 50, SELECT 100, two calls 200, three
    # WHILE tests 300, via 100 ms (steps of 10 ms)
    assert t == pytest.approx(0.75, abs=0.025)


def _runtime_of(tmp_path, text):
    clock = Clock()
    rt = Runtime(FakeArm(clock), FakeIo(clock), devices=HostDevices(tmp_path))
    program, diags = check_source(text, "waits.pdl")
    assert program is not None, diags
    rt.load(program)
    return rt
