"""`vrc bench interpreter`: PDL2 parse + check throughput and runtime statement rate.

- parse + check: a generated 10,000-line program (declarations, routines, loops, IF/SELECT,
  WRITE, MOVE), spans kept; figure in lines/s (target >= 10,000).
- runtime: an arithmetic WHILE loop of simple assignments against null ports; figure in simple
  statements/s (target >= 200,000), counting each assignment and each loop test.
- current_line: the cost of ``Runtime.current_line()`` (read every bus cycle), ns per call.

The rates are the best of 5 repetitions (the run least disturbed by other load on a shared
machine, as ``timeit`` recommends); the medians are reported beside them.
"""

from __future__ import annotations

import statistics
import time

from vrc.controller.bench.report import BenchReport, BenchRow, Better
from vrc.interpreter.checker import check
from vrc.interpreter.parser import parse
from vrc.interpreter.runtime import Runtime


def generated_program(lines: int = 10_000) -> str:
    """A syntactically varied PDL2 program of about ``lines`` lines."""
    out = ["PROGRAM gen", "VAR", "  i, j, k : INTEGER", "  r : REAL", "  s : STRING[40]",
           "  p : POSITION", "  a : ARRAY[10] OF INTEGER", "ROUTINE f(x : INTEGER) : INTEGER",
           "BEGIN", "  RETURN(x * 2 + 1)", "END f", "BEGIN", "  i := 0", "  r := 0.0"]
    n = 0
    while len(out) < lines - 1:
        n += 1
        out += [
            f"  -- block {n}",
            "  FOR j := 1 TO 10 DO",
            f"    a[j] := (j * {n}) MOD 7 + f(j)",
            "  ENDFOR",
            f"  IF (i > {n}) AND NOT (r < 1.5) THEN",
            "    r := r / 2.0 + SIN(30.0)",
            "  ELSE",
            f"    i := i + {n} DIV 3",
            "  ENDIF",
            "  SELECT i MOD 3 OF",
            "    CASE (0):",
            "      s := STR_CAT('a', 'b')",
            "    ELSE:",
            "      k := 0x1F AND i",
            "  ENDSELECT",
            "  WRITE LUN_CRT ('n=', i::6, ' r=', r::8::3, NL)",
            f"  p := POS({n}.0, 0.0, 500.0, 0.0, 90.0, 0.0, '')",
            f"  WHILE k < {n % 5} DO k := k + 1; ENDWHILE",
        ]
    out.append("END gen")
    return "\n".join(out) + "\n"


class _NullArm:
    def submit(self, req):
        return 0


class _NullIo:
    def read(self, port, index):
        return False

    def write(self, port, index, value):
        pass


LOOP = """PROGRAM loop
VAR i, s, t : INTEGER
BEGIN
  i := 0
  s := 0
  WHILE i < {n} DO
    i := i + 1
    s := s + 2 * 3
    t := s - i
  ENDWHILE
END loop
"""


def _parse_check(text: str) -> float:
    t0 = time.perf_counter()
    prog = parse(text, "gen.pdl")
    check(prog, "gen.pdl")
    return time.perf_counter() - t0


def _runtime(n: int) -> float:
    rt = Runtime(_NullArm(), _NullIo(), budget=10 * n + 10)
    rt.load(parse(LOOP.format(n=n), "loop.pdl"))
    rt.activate("loop")
    t0 = time.perf_counter()
    rt.step(0.0)
    dt = time.perf_counter() - t0
    assert rt.idle
    return dt


def _current_line(calls: int = 100_000) -> float:
    rt = Runtime(_NullArm(), _NullIo())
    rt.load(parse("PROGRAM idle\nBEGIN\n  WAIT FOR $DIN[1]\nEND idle\n", "idle.pdl"))
    rt.activate("idle")
    rt.step(0.0)
    line = rt.current_line
    t0 = time.perf_counter()
    for _ in range(calls):
        line()
    dt = time.perf_counter() - t0
    assert line() == 3
    return dt / calls


def run(quick: bool = False) -> BenchReport:
    """Best and median figures over repetitions (fewer with ``quick``)."""
    lines = 2_000 if quick else 10_000
    text = generated_program(lines)
    n_lines = text.count("\n")
    parse("PROGRAM warm\nBEGIN\nEND warm\n")  # grammar build is not part of the figure
    reps = 1 if quick else 5
    pcs = [_parse_check(text) for _ in range(reps)]
    n = 20_000 if quick else 200_000
    rtimes = [_runtime(n) for _ in range(reps)]
    stmts = 4 * n + 3  # 3 assignments + 1 loop test per iteration, 2 initial assignments
    pc, pc_med = min(pcs), statistics.median(pcs)
    rt_best, rt_med = min(rtimes), statistics.median(rtimes)
    return BenchReport(
        section="interpreter",
        rows=(
            BenchRow("parse_check_lines_per_s", n_lines / pc, "lines/s", 10_000, Better.HIGHER),
            BenchRow("parse_check_lines_per_s_median", n_lines / pc_med, "lines/s",
                     better=Better.HIGHER),
            BenchRow("parse_check_time", pc, "s"),
            BenchRow("runtime_statements_per_s", stmts / rt_best, "stmt/s", 200_000,
                     Better.HIGHER),
            BenchRow("runtime_statements_per_s_median", stmts / rt_med, "stmt/s",
                     better=Better.HIGHER),
            BenchRow("current_line_ns", _current_line() * 1e9, "ns"),
        ),
        notes=f"{n_lines}-line generated program; arithmetic loop of {n} iterations; "
              f"best and median of {reps}",
    )
