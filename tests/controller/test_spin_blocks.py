"""The control unit runs the servo through the quiet ticks of a fused busy loop in long blocks
(full fidelity) or skips them (``--fidelity ideal``), the runtime applying them after
(``Runtime.spin_until`` / ``skip_ticks``, interpreter/spin.py). Each case runs with skipping
off (``spin.SKIP`` False: a block or a skip never passes an interpolation tick at which a
program spins, as before) and on: the summary (status, simulated time, error with line and
column, torques, path error), every program's variables, the console and the trace rows must be
the same, and the polling program's servo blocks drop from one per tick to a handful."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from vrc.controller.unit import ControlUnit, RunOptions
from vrc.interpreter import spin

INT_MAX = 2**31 - 1

POLL = """PROGRAM poll
VAR n : INTEGER
BEGIN
  n := {start}
  $TIMER[1] := 0
  WHILE $TIMER[1] < {ms} DO
    n := n + 1
  ENDWHILE
  WRITE LUN_CRT ('n=', n, NL)
END poll
"""

# non-monotone conditions, REPEAT, counters both ways, an empty body, straight code between
MIXED = """PROGRAM mixed
VAR n, m, k : INTEGER
BEGIN
  n := 0
  m := 5
  k := 0
  $TIMER[1] := 0
  REPEAT
    n := n + 3
    m := m - 2
  UNTIL ($TIMER[1] MOD 400) >= 390
  WRITE LUN_CRT ('a ', n, ' ', m, ' ', $TIMER[1], NL)
  WHILE ((($TIMER[1] DIV 100) MOD 4) <> 3) OR ($TIMER[1] < 500) DO
    k := k + 1000
  ENDWHILE
  WRITE LUN_CRT ('b ', k, ' ', $TIMER[1], NL)
  WHILE $TIMER[1] MOD 250 < 240 DO
  ENDWHILE
  WRITE LUN_CRT ('c ', $TIMER[1], NL)
END mixed
"""

# two programs: the main one spins, the other spins on its own timer, then DELAYs and writes
MAIN = """PROGRAM main
VAR n : INTEGER
BEGIN
  n := 0
  ACTIVATE helper
  $TIMER[1] := 0
  WHILE $TIMER[1] < 900 DO
    n := n + 1
  ENDWHILE
  WRITE LUN_CRT ('main ', n, NL)
END main
"""

HELPER = """PROGRAM helper
VAR c, d : INTEGER
BEGIN
  c := 0
  d := 0
  $TIMER[2] := 0
  WHILE $TIMER[2] < 330 DO
    c := c + 2
  ENDWHILE
  WHILE d < 3 DO
    DELAY 170
    d := d + 1
    WRITE LUN_CRT ('helper ', c, ' ', d, NL)
  ENDWHILE
END helper
"""

# a WHEN enabled while the program spins: it samples every tick, no tick is skipped while it
# is enabled (a condition is disabled when it fires, unless NODISABLE)
WHEN = """PROGRAM watch
VAR n, w : INTEGER
BEGIN
  n := 0
  w := 0
  CONDITION[1] {nodisable}:
    WHEN $TIMER[1] > 400 DO
      w := w + 1
  ENDCONDITION
  $TIMER[1] := 0
  ENABLE CONDITION[1]
  WHILE $TIMER[1] < 700 DO
    n := n + 1
  ENDWHILE
  WRITE LUN_CRT ('w=', w, ' n=', n, NL)
END watch
"""


def _write(folder: Path, text: str) -> Path:
    name = text.split()[1]
    path = folder / f"{name}.pdl"
    path.write_text(text)
    return path


def _run(program: Path, skip: bool, monkeypatch, **kw):
    """(summary without the wall time, {program: {variable: value}}, console, trace text,
    servo blocks run, ideal cycles run) of one run with skipping ``skip``."""
    monkeypatch.setattr(spin, "SKIP", skip)
    if "trace" in kw:
        kw["trace"] = kw["trace"].with_suffix(f".{int(skip)}.csv")
    options = RunOptions(program=program, **kw)
    out = []
    unit = ControlUnit(options, write=out.append)
    unit.load(program, None)
    calls = {"run_block": 0, "cycle": 0}
    for name in calls:
        real = getattr(unit.servo, name, None)
        if real is not None:
            def counting(*args, _real=real, _name=name, **kwargs):
                calls[_name] += 1
                return _real(*args, **kwargs)

            setattr(unit.servo, name, counting)
    summary = dataclasses.asdict(unit.run())
    summary.pop("wall_s")
    cells = {prog: {key: cell.v for key, cell in compiled.cells.items()}
             for prog, compiled in unit.runtime.compiled.items()}
    trace = options.trace.read_text() if options.trace is not None else None
    return summary, cells, "".join(out), trace, calls["run_block"], calls["cycle"]


def _both(program: Path, monkeypatch, **kw):
    ticked = _run(program, False, monkeypatch, **kw)
    skipped = _run(program, True, monkeypatch, **kw)
    assert skipped[:4] == ticked[:4]
    return ticked, skipped


def test_the_polling_program_runs_in_a_handful_of_blocks(tmp_path, monkeypatch):
    """1 s of polling at 500 iterations a tick: one block per 10 ms tick before, a few now."""
    ticked, skipped = _both(_write(tmp_path, POLL.format(start=0, ms=1000)), monkeypatch)
    summary, cells, out = skipped[:3]
    assert summary["status"] == "ENDED"
    assert summary["simulated_s"] == pytest.approx(1.0, abs=0.1)
    assert cells["POLL"]["N"] == 100 * 500 and out == "n=50000\n"
    assert ticked[4] >= 90
    assert skipped[4] <= 5


def test_a_counter_overflowing_mid_run_fails_at_the_same_tick_and_place(tmp_path, monkeypatch):
    ticked, skipped = _both(_write(tmp_path, POLL.format(start=INT_MAX - 123_456, ms=5000)),
                            monkeypatch)
    summary = skipped[0]
    assert summary["status"] == "ERROR"
    assert "poll.pdl:7:10" in summary["message"] and "overflow" in summary["message"]
    assert skipped[1]["POLL"]["N"] == INT_MAX
    assert skipped[4] < ticked[4] / 10


@pytest.mark.parametrize("fidelity", ["full", "ideal"])
def test_non_monotone_conditions_and_repeat_loops(tmp_path, monkeypatch, fidelity):
    ticked, skipped = _both(_write(tmp_path, MIXED), monkeypatch, fidelity=fidelity)
    a, b, c = (int(line.split()[-1]) for line in skipped[2].splitlines())  # $TIMER[1] at each end
    assert 390 <= a < 400  # (full fidelity: the ticks fall on 4 ms cycles, not every 10 ms)
    assert (b // 100) % 4 == 3 and 700 <= b < 710
    assert c % 250 >= 240 and 740 <= c < 750
    if fidelity == "full":
        assert skipped[4] < ticked[4] / 5
    else:
        assert skipped[5] < ticked[5] / 5


@pytest.mark.parametrize("fidelity", ["full", "ideal"])
def test_two_programs_spinning_and_delaying(tmp_path, monkeypatch, fidelity):
    """The budget is shared by the two programs while both run (250 iterations a tick each),
    the helper's DELAYs end the quiet stretches where they end."""
    main = _write(tmp_path, MAIN)
    helper = _write(tmp_path, HELPER)
    ticked, skipped = _both(main, monkeypatch, fidelity=fidelity, programs=(helper,))
    cells = skipped[1]
    assert cells["HELPER"]["D"] == 3
    assert cells["HELPER"]["C"] % 500 == 0 and cells["MAIN"]["N"] > 250 * 90
    if fidelity == "full":
        assert skipped[4] < ticked[4] / 5
    else:
        assert skipped[5] < ticked[5] / 5


@pytest.mark.parametrize("nodisable", [False, True])
def test_a_when_condition_keeps_every_tick_while_it_is_enabled(tmp_path, monkeypatch, nodisable):
    program = _write(tmp_path, WHEN.format(nodisable="NODISABLE " if nodisable else ""))
    ticked, skipped = _both(program, monkeypatch)
    assert skipped[2].startswith("w=1 ")  # (fired as the condition turned true)
    if nodisable:  # enabled to the end
        assert skipped[4] == ticked[4]
    else:  # fired at 400 ms and disabled: the rest is skipped
        assert ticked[4] - 40 < skipped[4] < ticked[4] - 20


def test_the_trace_rows_are_the_tick_by_tick_runs(tmp_path, monkeypatch):
    """--trace: every cycle's row (time, joints, torques, line), block or not."""
    ticked, skipped = _both(_write(tmp_path, MIXED), monkeypatch, trace=tmp_path / "t.csv")
    rows = skipped[3].splitlines()
    assert len(rows) > 180  # (a header and one row per 4 ms cycle, 0.74 s)
    assert skipped[4] < ticked[4] / 5


def test_a_delay_longer_than_the_blocked_limit_runs_in_blocks(tmp_path, monkeypatch):
    """A program waiting for a known time is never found blocked before it, so the blocked
    limit (10 s) does not cut its blocks: 12 s of DELAY in half-second blocks, as cycle by
    cycle."""
    program = _write(tmp_path, "PROGRAM wait\nBEGIN\n  DELAY 12000\nEND wait\n")
    blocks = _run(program, True, monkeypatch)
    out = []
    unit = ControlUnit(RunOptions(program=program), write=out.append)
    unit.max_block_cycles = 1
    unit.load(program, None)
    single = dataclasses.asdict(unit.run())
    single.pop("wall_s")
    assert blocks[0] == single
    assert blocks[0]["status"] == "ENDED"
    assert blocks[4] <= 30 and blocks[5] < 20  # (blocks, cycles run one by one)


# polling while a motion runs (ADVANCE: the program goes on during the move), then moving back
MOVING = """PROGRAM moving
VAR n : INTEGER
BEGIN
  n := 0
  $TIMER[1] := 0
  MOVE JOINT TO {20, -10, 15, 0, 30, 0} ADVANCE
  WHILE $TIMER[1] < 800 DO
    n := n + 1
  ENDWHILE
  WRITE LUN_CRT ('n=', n, NL)
  MOVE JOINT TO {0, 0, 0, 0, 0, 0}
END moving
"""


@pytest.mark.parametrize("fidelity", ["full", "ideal"])
def test_polling_while_a_motion_runs(tmp_path, monkeypatch, fidelity):
    """The motion's start and end times, the path error and the torques are those of the run
    that steps every tick (ideal fidelity: its quiet stretches' torques are computed at once,
    equal to rounding, as tests/integration/test_ideal_skip.py finds)."""
    program = _write(tmp_path, MOVING)
    runs = []
    for skip in (False, True):
        monkeypatch.setattr(spin, "SKIP", skip)
        unit = ControlUnit(RunOptions(program=program, fidelity=fidelity), write=lambda t: None)
        unit.load(program, None)
        servo = unit.servo
        calls = [0]
        real = servo.run_block if fidelity == "full" else servo.cycle

        def counting(*args, _real=real, _calls=calls, **kwargs):
            _calls[0] += 1
            return _real(*args, **kwargs)

        setattr(servo, "run_block" if fidelity == "full" else "cycle", counting)
        summary = dataclasses.asdict(unit.run())
        summary.pop("wall_s")
        torque = summary.pop("peak_torque_nm")
        moves = [(e.state, e.started_at, e.ended_at) for e in unit.queue.entries()]
        runs.append((summary, torque, moves, unit.runtime.compiled["MOVING"].cells["N"].v,
                     calls[0]))
    (a, ta, ma, na, ca), (b, tb, mb, nb, cb) = runs
    assert a["status"] == "ENDED" and a["moves"] == 2
    assert (a, ma, na) == (b, mb, nb)
    assert ta == pytest.approx(tb, rel=1e-9, abs=1e-9)
    assert na > 70 * 500
    assert cb < ca / 5  # (servo blocks, or ideal cycles stepped)


@pytest.mark.parametrize(("fidelity", "hz", "cost_us"), [
    ("full", 400.0, 20.0), ("full", 250.0, 7.0), ("full", 100.0, 2000.0), ("ideal", 400.0, 3.0)])
def test_other_tick_rates_and_statement_costs(tmp_path, monkeypatch, fidelity, hz, cost_us):
    """Ticks of 2.5 ms (``$TIMER`` readings on the rounding half; with the 4 ms bus cycle not
    every cycle has a tick) and 4 ms, budgets of 5 to 1333 iterations a tick."""
    ticked, skipped = _both(_write(tmp_path, MIXED), monkeypatch, fidelity=fidelity,
                            interpolation_hz=hz, statement_cost_us=cost_us)
    assert skipped[0]["status"] == "ENDED"
    # servo calls: blocks and single cycles (a tick at every cycle leaves no block to run)
    assert sum(skipped[4:]) < sum(ticked[4:]) / 3


# the other program waits for an input the I/O scenario sets at 0.37 s and pulses an output
WATCHER = """PROGRAM watcher
BEGIN
  WAIT FOR $DIN[1]
  PULSE $DOUT[2] FOR 90
  WRITE LUN_CRT ('input at ', $TIMER[1] > 0, NL)
END watcher
"""

POLL_IO = """PROGRAM pollio
VAR n : INTEGER
BEGIN
  n := 0
  ACTIVATE watcher
  $TIMER[1] := 0
  WHILE $TIMER[1] < 800 DO
    n := n + 1
  ENDWHILE
  WRITE LUN_CRT ('n=', n, ' out ', $DOUT[2], NL)
END pollio
"""

IO = """[[event]]
at = 0.37
set = "$DIN[1]"
value = true
"""


@pytest.mark.parametrize("fidelity", ["full", "ideal"])
def test_an_input_event_and_a_pulse_seen_by_another_program(tmp_path, monkeypatch, fidelity):
    main = _write(tmp_path, POLL_IO)
    watcher = _write(tmp_path, WATCHER)
    io = tmp_path / "pollio.io.toml"
    io.write_text(IO)
    ticked, skipped = _both(main, monkeypatch, fidelity=fidelity, programs=(watcher,), io_file=io)
    assert skipped[0]["status"] == "ENDED" and skipped[0]["io_changes"] >= 3
    assert "input at TRUE" in skipped[2] and "out FALSE" in skipped[2]
    counted = 4 if fidelity == "full" else 5
    assert skipped[counted] < ticked[counted] / 3


@pytest.mark.parametrize("fault", ["drive:2@0.45", "heartbeat:3@0.41", "tpdo:3@0.41",
                                   "node:3@0.41", "estop:0@0.41"])
def test_a_fault_injected_while_a_program_spins(tmp_path, monkeypatch, fault):
    """The fault ends the run at the same cycle, the counter where it was."""
    from vrc.controller.unit import Injection

    ticked, skipped = _both(_write(tmp_path, POLL.format(start=0, ms=1000)), monkeypatch,
                            inject=(Injection.parse(fault),))
    assert skipped[0]["status"] == "FAULT"
    assert 0 < skipped[1]["POLL"]["N"] < 50 * 500
    assert skipped[4] < ticked[4] / 3
