"""What makes a run faster must not change what it computes (issue 12):

* the motion queue's block prediction (the references of the coming cycles at once) gives, cycle
  by cycle, the very floats of the queue that computes each cycle on its own — through HOLD,
  START, override slews, a motion joined into a running chain, settling and CANCEL;
* the plan cache serves a repeated move the plan the planner makes for it, and plans anew what
  differs (an override);
* the steady path clock's accumulated path times are the clock's own steps.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from vrc.controller.motion import _KnotGrid
from vrc.controller.timescale import PathClock
from vrc.controller.unit import ControlUnit, RunOptions, _steady_taus

from tests.integration.conftest import PROGRAMS

# blended LINEAR and JOINT moves (a chain the planner joins), a Cartesian stop, a DELAY, the
# override changed by the program (the path clock slews), a motion submitted while another runs
BLENDS = """PROGRAM blends
VAR a, b, c : POSITION
BEGIN
  a := POS(550, -150, 400, 0, 180, 0, '')
  b := POS(550, 150, 400, 0, 180, 0, '')
  c := POS(450, 0, 550, 0, 180, 0, '')
  MOVE TO a
  $LIN_SPD := 0.4
  MOVEFLY LINEAR TO b ADVANCE
  MOVEFLY JOINT TO c ADVANCE
  MOVE LINEAR TO a
  DELAY 200
  $ARM_OVR := 40
  MOVE TO b
  $ARM_OVR := 100
  MOVEFLY TO c ADVANCE
  MOVE LINEAR TO a
END blends
"""


@pytest.fixture
def whole_knot_blocks(monkeypatch):
    """Knot windows as large as their block: each block sampled whole when first used."""
    def use(whole: bool) -> None:
        monkeypatch.setattr(_KnotGrid, "WINDOW_MIN", 10**9 if whole else 8)
    return use


def _unit(program, fidelity: str, predict: bool, **kw) -> ControlUnit:
    options = RunOptions(program=program, fidelity=fidelity, **kw)
    unit = ControlUnit(options, write=lambda text: None)
    unit.skip_quiet_cycles = False  # every cycle through the queue
    unit.queue.predict = predict
    unit.load(program, None)
    return unit


def _cycles(unit: ControlUnit, script: dict | None = None, limit: int = 20_000):
    """Run cycle by cycle (``script``: cycle -> action on the unit); per cycle the reference
    given to the servo, the measured joints, the motion states and the commanded pose."""
    script = script or {}
    rows = []
    real = unit.servo.cycle

    def cycle(ref_cmd, ref_pos, *args):
        rows.append([ref_cmd.q.copy(), ref_cmd.qd.copy(), ref_cmd.qdd.copy(), ref_pos.q.copy()])
        return real(ref_cmd, ref_pos, *args)

    unit.servo.cycle = cycle
    unit.drives_on()
    unit.start_program()
    for k in range(limit):
        if k in script:
            script[k](unit)
        unit.step_cycle()
        pose = unit.queue.current_trajectory_pose()
        rows[-1] += [unit.q.copy(), unit.q_ref.copy(),
                     tuple(e.state for e in unit.queue.entries()),
                     None if pose is None else pose.copy()]
        if unit.state.value in ("ENDED", "ERROR"):
            break
    return rows, unit


def _assert_same(a, b) -> None:
    assert len(a) == len(b)
    for k, (ra, rb) in enumerate(zip(a, b, strict=True)):
        for x, y in zip(ra, rb, strict=True):
            if isinstance(x, np.ndarray):
                assert np.array_equal(x, y), f"cycle {k} differs"
            else:
                assert x == y, f"cycle {k} differs"


#: from outside the program, at these cycles: HOLD, START, a pendant override and back, CANCEL
SCRIPT = {150: lambda u: u.hold(), 260: lambda u: u.resume(),
          400: lambda u: u.set_override(55.0), 520: lambda u: u.set_override(100.0),
          900: lambda u: u.queue.cancel(False)}


@pytest.fixture
def blends(tmp_path):
    path = tmp_path / "blends.pdl"
    path.write_text(BLENDS)
    return path


def test_block_prediction_is_the_cycle_by_cycle_reference_through_hold_and_cancel(
        blends, whole_knot_blocks):
    """Perfect servo, HOLD / START / a pendant override / CANCEL ALL from outside the program:
    every cycle's reference, measured joints, states and commanded pose are the same floats
    as cycle by cycle with whole knot blocks."""
    script = SCRIPT
    runs = []
    predicted = []
    for predict in (False, True):
        whole_knot_blocks(not predict)
        unit = _unit(blends, "ideal", predict)
        calls = [0]
        real = unit.queue._predict

        def counting(*args, real=real, calls=calls):
            calls[0] += 1
            return real(*args)

        unit.queue._predict = counting
        rows, unit = _cycles(unit, script)
        runs.append(rows)
        predicted.append(calls[0])
    _assert_same(*runs)
    # cycle by cycle: one prediction per moving cycle; with blocks: far fewer
    assert predicted[1] * 4 < predicted[0]


def test_block_prediction_is_the_cycle_by_cycle_reference_on_the_drive_stack(
        blends, whole_knot_blocks):
    """Full fidelity (the servo's leads: set-points ahead, between the knots; HOLD, START, an
    override and a CANCEL from outside): the whole run, settling on measured positions
    included, is the same floats."""
    runs = []
    for predict in (False, True):
        whole_knot_blocks(not predict)
        runs.append(_cycles(_unit(blends, "full", predict), SCRIPT)[0])
    _assert_same(*runs)


def _pack(**kw) -> ControlUnit:
    program = PROGRAMS / "pack.pdl"
    options = RunOptions(program=program, fidelity="ideal", cycles=4,
                         io_file=PROGRAMS / "pack.io.toml", vars_file=PROGRAMS / "pack.var", **kw)
    unit = ControlUnit(options, write=lambda text: None)
    unit.load(program, options.vars_file)
    return unit


def test_the_plan_cache_serves_a_cyclic_program_the_plans_it_would_make():
    cached = _pack()
    fresh = _pack()
    fresh.arm.plans.size = 0  # nothing kept: every move planned anew
    a, b = cached.run(), fresh.run()
    assert cached.arm.plans.hits >= 6 and fresh.arm.plans.hits == 0
    assert a.cycle_times_s == b.cycle_times_s
    assert a.peak_torque_nm == b.peak_torque_nm
    assert a.max_arrival_error_mm == b.max_arrival_error_mm
    for x, y in zip(cached.queue.entries(), fresh.queue.entries(), strict=True):
        assert x.t_end - x.t_start == y.t_end - y.t_start
        assert np.array_equal(x.target_q, y.target_q)
        t = np.linspace(0.0, x.segment.duration, 7)
        assert np.array_equal(x.segment.sample_many(t).q, y.segment.sample_many(t).q)


def test_the_plan_cache_plans_anew_what_the_override_changes(tmp_path):
    """Back and forth between two JOINTPOS: from the second round on, each move starts where
    the same move started before and gets that plan; the same move at 50 % $PROG_SPD_OVR is
    a new plan, twice as long; back at 100 % the earlier plans again."""
    path = tmp_path / "ovr.pdl"
    path.write_text("PROGRAM ovr\nVAR j, k : JOINTPOS\n    i : INTEGER\nBEGIN\n"
                    "  j := {0, -30, -60, 0, 30, 0}\n  k := {40, -10, -30, 20, 60, 10}\n"
                    "  FOR i := 1 TO 3 DO\n    MOVE TO j\n    MOVE TO k\n  ENDFOR\n"
                    "  MOVE TO j\n  $PROG_SPD_OVR := 50\n  MOVE TO k\n"
                    "  $PROG_SPD_OVR := 100\n  MOVE TO j\n  MOVE TO k\nEND ovr\n")
    unit = ControlUnit(RunOptions(program=path, fidelity="ideal"), write=lambda text: None)
    unit.load(path, None)
    assert unit.run().status == "ENDED"
    segments = [e.segment for e in unit.queue.entries()]
    # the first of each plan, by position: home->j, j->k, k->j, j->k (from k->j's end), ...
    assert [next(i for i, s in enumerate(segments) if s is x) for x in segments] == \
        [0, 1, 2, 3, 2, 3, 2, 7, 2, 3]
    assert unit.arm.plans.hits == 5 and unit.arm.plans.misses == 5
    assert segments[7].duration == pytest.approx(2.0 * segments[3].duration, rel=1e-9)
    assert np.array_equal(segments[7].q0, segments[3].q0)  # only the override differed


@pytest.mark.parametrize("rate", [1.0, 0.4, 0.123456789])
def test_steady_path_times_are_the_clocks_own_steps(rate):
    clock = PathClock()
    clock.set_override(rate)
    for _ in range(300):  # slew to the override, then steady
        clock.advance(0.01)
    clock.tau = 3.0000001
    twin = copy.copy(clock)
    steps = [clock.advance(0.004).tau for _ in range(777)]
    assert _steady_taus(twin, 0.004, 777) == steps
    assert (twin.tau, twin.rate, twin.rate_dot) == (clock.tau, clock.rate, clock.rate_dot)


def _poll(tmp_path, body: str, **kw):
    path = tmp_path / "poll.pdl"
    path.write_text(f"PROGRAM poll\nVAR n : INTEGER\nBEGIN\n  n := 0\n{body}END poll\n")
    unit = ControlUnit(RunOptions(program=path, fidelity="ideal", statement_cost_us=2000.0,
                                  **kw), write=lambda text: None)
    unit.load(path, None)
    return unit.run()


def test_a_program_computing_or_delaying_longer_than_the_blocked_limit_is_not_blocked(tmp_path):
    """A polling loop and a DELAY go on by themselves: they run to their end past the 10 s
    after which a program that waits for nothing that can change is stopped as blocked."""
    poll = _poll(tmp_path, "  $TIMER[1] := 0\n  WHILE $TIMER[1] < 12000 DO\n    n := n + 1\n"
                           "  ENDWHILE\n")
    assert poll.status == "ENDED" and poll.simulated_s == pytest.approx(12.0, abs=0.02)
    delay = _poll(tmp_path, "  DELAY 11000\n")
    assert delay.status == "ENDED" and delay.simulated_s == pytest.approx(11.0, abs=0.02)
    stuck = _poll(tmp_path, "  WAIT FOR $DIN[1]\n", blocked_after=2.0)
    assert stuck.status == "BLOCKED" and stuck.simulated_s == pytest.approx(2.0, abs=0.05)


@pytest.mark.parametrize("name", ["pallet", "weld", "transfer", "sorter"])
def test_shipped_programs_in_blocks_are_their_cycle_by_cycle_runs(name):
    """Full fidelity: the quiet stretches run as blocks of cycles in one servo call (the unit's
    default) give the summary, the motions' times and the console of the run cycle by cycle
    (tests/controller/test_unit_blocks.py: the traces too, and the pendant, faults)."""
    program = PROGRAMS / f"{name}.pdl"
    runs = []
    for blocks in (False, True):
        io = program.with_suffix("").with_suffix(".io.toml")
        cell = program.with_suffix("").with_suffix(".cell.toml")
        options = RunOptions(program=program, vars_file=program.with_suffix(".var"),
                             io_file=io if io.is_file() else None,
                             cell=cell if cell.is_file() else None, until=3.0)
        out = []
        unit = ControlUnit(options, write=out.append)
        if not blocks:
            unit.max_block_cycles = 1
        unit.load(program, options.vars_file)
        summary = dataclasses.asdict(unit.run())
        summary.pop("wall_s")
        runs.append((summary, [(e.state, e.started_at, e.ended_at, e.arrival_error)
                               for e in unit.queue.entries()], "".join(out)))
    assert runs[0] == runs[1]
    assert runs[1][0]["moves"] > 0
