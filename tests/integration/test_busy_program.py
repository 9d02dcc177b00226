"""A program that polls without DELAY runs at its controller's pace: the number of loop
iterations per simulated second is the interpreter time (ticks × tick / statement cost), not
whatever the host can do."""

from __future__ import annotations

import pytest
from vrc.controller.unit import ControlUnit, RunOptions

POLL = """PROGRAM poll
VAR n : INTEGER
BEGIN
  n := 0
  $TIMER[1] := 0
  WHILE $TIMER[1] < 1000 DO
    n := n + 1
  ENDWHILE
  WRITE LUN_CRT (n, NL)
END poll
"""


@pytest.mark.parametrize("cost_us", [20.0, 50.0])
def test_a_polling_loop_runs_tick_over_cost_iterations_per_tick(tmp_path, cost_us):
    program = tmp_path / "poll.pdl"
    program.write_text(POLL)
    out = []
    unit = ControlUnit(RunOptions(program=program, fidelity="ideal", statement_cost_us=cost_us),
                       write=out.append)
    unit.load(program)
    summary = unit.run()
    assert summary.status == "ENDED"
    n = int("".join(out).split()[0])
    per_tick = round(0.01 / (cost_us * 1e-6))
    ticks = 100  # one simulated second of 10 ms ticks
    assert abs(n - ticks * per_tick) <= 2 * per_tick
    assert summary.simulated_s == pytest.approx(1.0, abs=0.03)
