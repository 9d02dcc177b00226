"""Blocks of quiet bus cycles (issue 12): at full fidelity the control unit runs the cycles in
which nothing can happen but the motion running on as one ``ServoSim.run_block`` call. The
oracle is the same unit cycle by cycle (``max_block_cycles = 1``): the same summary, the same
trace (every cycle's row, byte for byte), the same motion start and end times — with the arm
driven from outside (HOLD, START, override, CANCEL between cycles), through I/O waits, hands,
fly-by, DELAY and PULSE, and injected faults (a block ends at the fault's cycle).

With ``run_block``'s reference path (the cycle loop, ``ServoSim.block_path = False``) the runs
are byte-identical, traces included; with its compiled block path (the default) the summaries
are identical and the traces equal to 1e-9 (the compiled drives may write a -0.0 where Python
wrote 0.0, or differ in the last bits: the servo's own equivalence tests hold it to 1e-9).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from vrc.controller.motion import MotionQueue
from vrc.controller.unit import ControlUnit, Injection, RunOptions

PROGRAMS = Path(__file__).resolve().parents[2] / "programs"

# DELAY, PULSE and a WAIT FOR on the output, fly-by (a chain of three), the override changed by
# the program while a motion runs (ADVANCE: the path clock slews inside a block), a CANCEL
# CURRENT of the running motion, a joint-space termination
MIXED = """PROGRAM mixed
VAR a, b, c : POSITION
BEGIN
  a := POS(550, -150, 400, 0, 180, 0, '')
  b := POS(550, 150, 400, 0, 180, 0, '')
  c := POS(450, 0, 550, 0, 180, 0, '')
  MOVE TO a
  DELAY 150
  PULSE $DOUT[4] FOR 120
  WAIT FOR $DOUT[4] = OFF
  $LIN_SPD := 0.4
  MOVEFLY LINEAR TO b ADVANCE
  MOVEFLY JOINT TO c ADVANCE
  MOVE LINEAR TO a
  $LIN_SPD := 0.2
  MOVE LINEAR TO b ADVANCE
  DELAY 300
  $ARM_OVR := 40
  DELAY 400
  $ARM_OVR := 100
  DELAY 300
  CANCEL CURRENT
  DELAY 700
  $TERM_TYPE := JNT_FINE
  MOVE TO c
END mixed
"""


def _run(program: Path, blocks: bool, tmp_path: Path, script: dict | None = None,
         limit: int | None = None, trace: bool = True, reference: bool = False, **kw):
    """The run of ``program`` (cycle by cycle unless ``blocks``): (summary without its wall
    time, the motions' (state, start, end, arrival error), trace bytes, console, cycles run in
    blocks, blocks ended early). ``script``: cycle number -> action on the unit between cycles;
    ``limit``: the most cycles a block may run; ``trace``: write the trace (without, a block's
    path errors are screened: controller.path_error); ``reference``: ``run_block`` cycle by
    cycle (its reference path)."""
    var = program.with_suffix(".var")
    io = program.with_suffix("").with_suffix(".io.toml")
    trace = tmp_path / f"{program.stem}-{int(blocks)}.csv" if trace else None
    options = RunOptions(program=program, vars_file=var if var.is_file() else None,
                         io_file=io if io.is_file() else None, trace=trace, **kw)
    out = []
    unit = ControlUnit(options, write=out.append)
    if not blocks:
        unit.max_block_cycles = 1
    elif limit is not None:
        unit.max_block_cycles = limit
        unit.min_block_cycles = 2
    default = unit.max_block_cycles
    unit.servo.block_path = not reference
    unit.load(program, options.vars_file)
    run_block = unit.servo.run_block
    counts = {"cycles": 0, "early": 0, "longest": 0}

    def counting(ref_cmd, ref_pos):
        block = run_block(ref_cmd, ref_pos)
        counts["cycles"] += block.cycles
        counts["early"] += block.cycles < len(ref_cmd)
        counts["longest"] = max(counts["longest"], len(ref_cmd))
        return block

    unit.servo.run_block = counting
    script = dict(script or {})
    start = []

    def progress(t: float) -> None:
        """Between cycles: the scripted actions at their cycle; blocks end at the next one."""
        if not start:
            start.append(t - unit.cycle_s)
        k = round((t - start[0]) / unit.cycle_s)
        if k in script:
            script.pop(k)(unit)
        ahead = [c - k for c in script if c > k]
        if blocks:
            unit.max_block_cycles = min([default, *ahead])

    summary = dataclasses.asdict(unit.run(progress))
    summary.pop("wall_s")
    moves = [(e.state, e.started_at, e.ended_at, e.arrival_error)
             for e in unit.queue.entries()]
    return (summary, moves, trace.read_bytes() if trace else b"", "".join(out), counts)


def _assert_same_runs(program: Path, tmp_path: Path, **kw) -> dict:
    a = _run(program, False, tmp_path, **kw)
    b = _run(program, True, tmp_path, **kw)
    assert a[0] == b[0]  # the summary
    assert a[1] == b[1]  # each motion's state, start, end and arrival error
    if kw.get("reference"):
        assert a[2] == b[2]  # the trace, every cycle's row, byte for byte
    else:
        _assert_same_trace(a[2], b[2])
    assert a[3] == b[3]  # the console
    assert a[4]["cycles"] == 0
    return {"summary": b[0], **b[4]}


def _assert_same_trace(a: bytes, b: bytes) -> None:
    """Two traces with the same rows and columns, the numbers equal to 1e-9."""
    rows_a, rows_b = a.decode().splitlines(), b.decode().splitlines()
    assert len(rows_a) == len(rows_b) and rows_a[:1] == rows_b[:1]
    for k, (x, y) in enumerate(zip(rows_a[1:], rows_b[1:], strict=True), 1):
        if x == y:
            continue
        for u, v in zip(x.split(","), y.split(","), strict=True):
            if u != v:
                assert abs(float(u) - float(v)) <= 1e-9, f"row {k}: {u} != {v}"


@pytest.mark.parametrize("control, trace, reference", [
    ("decentralized", True, True), ("decentralized", True, False),
    ("decentralized", False, False), ("computed-torque", False, False)])
def test_pack_in_blocks_is_the_cycle_by_cycle_run(control, trace, reference, tmp_path):
    """pack (WAIT FOR an input, hands with a payload, I/O rules): most cycles run in blocks."""
    got = _assert_same_runs(PROGRAMS / "pack.pdl", tmp_path, control=control, cycles=1,
                            trace=trace, reference=reference)
    cycles = round(got["summary"]["simulated_s"] / (got["summary"]["bus_cycle_ms"] * 1e-3))
    assert got["cycles"] > 0.8 * cycles


@pytest.fixture
def mixed(tmp_path):
    path = tmp_path / "mixed.pdl"
    path.write_text(MIXED)
    return path


def test_program_waits_fly_by_override_and_cancel_in_blocks(mixed, tmp_path):
    """(Without a trace: the path errors screened; the pendant test below traces this run.)"""
    got = _assert_same_runs(mixed, tmp_path, trace=False)
    assert got["summary"]["status"] == "ENDED" and got["cycles"] > 0


# a program computing (a polling loop: it acts at every tick) while its motion runs
BUSY = """PROGRAM busy
VAR n : INTEGER
BEGIN
  n := 0
  MOVE JOINT TO {10, 20, 30, 0, 40, 0} ADVANCE
  $TIMER[1] := 0
  WHILE $TIMER[1] < 600 DO
    n := n + 1
  ENDWHILE
  WRITE LUN_CRT ('counted ', n > 0, NL)
END busy
"""


def test_a_busy_program_runs_its_ticks_between_blocks(tmp_path):
    """The blocks run from one tick's cycle to the next: the program computes at each."""
    path = tmp_path / "busy.pdl"
    path.write_text(BUSY)
    got = _assert_same_runs(path, tmp_path, control="computed-torque")
    assert got["summary"]["status"] == "ENDED" and got["cycles"] > 0


def test_a_busy_program_at_rest_in_short_blocks(tmp_path):
    """Decentralized (4 ms cycles, 2.5 per 10 ms tick), blocks of 2 cycles allowed: a busy
    program at rest runs each stretch between its ticks as a block of the hold position, the
    same run as cycle by cycle (the hold rows reused from block to block)."""
    path = tmp_path / "busy.pdl"
    path.write_text(BUSY.replace("  MOVE JOINT TO {10, 20, 30, 0, 40, 0} ADVANCE\n", ""))
    got = _assert_same_runs(path, tmp_path, limit=3)
    assert got["summary"]["status"] == "ENDED" and got["cycles"] > 0 and got["longest"] <= 3


#: from outside the program, between cycles: HOLD, START, a pendant override and back, CANCEL
SCRIPT = {150: lambda u: u.hold(), 260: lambda u: u.resume(),
          400: lambda u: u.set_override(55.0), 520: lambda u: u.set_override(100.0),
          900: lambda u: u.queue.cancel(False)}


def test_pendant_actions_between_blocks(mixed, tmp_path):
    """The pendant acts between cycles: a block ends at each action's cycle (the live view's
    limit of a few cycles per block too)."""
    got = _assert_same_runs(mixed, tmp_path, script=SCRIPT, limit=3)
    assert got["cycles"] > 0 and got["longest"] <= 3


@pytest.mark.parametrize("inject", ["drive:3@1.3", "heartbeat:2@1.1", "tpdo:1@1.2",
                                    "node:5@1.25", "estop:0@1.4"])
def test_injected_faults_end_a_block_at_their_cycle(inject, tmp_path):
    """The fault's stop and its recording (the controlled stop traced) as cycle by cycle."""
    got = _assert_same_runs(PROGRAMS / "pack.pdl", tmp_path, until=2.5,
                            inject=(Injection.parse(inject),))
    assert got["summary"]["status"] == "FAULT"
    if inject.startswith("heartbeat"):  # found by the master inside a block: it ends there
        assert got["early"] >= 1


def test_a_planned_block_changes_the_queue_only_when_committed():
    """plan_block leaves the queue as it was; commit_block of the first cycles leaves it as
    that many reference() calls do (a block ended early), the next cycle's reference the same."""
    from vrc.controller.model import load_robot
    from vrc.planner.blend import join
    from vrc.planner.joint import plan_ptp

    robot = load_robot("puma560")
    q0 = robot.home.copy()
    q1 = q0 + np.array([0.6, -0.3, 0.4, 0.2, 0.5, 0.3])
    seg = plan_ptp(robot, q0, q1)
    queues = [MotionQueue(robot, lambda s, f: join(robot, s, f), q0) for _ in range(2)]
    leads = (0.006, 0.008)
    for queue in queues:
        queue.submit(seg, None, _term())
        for k in range(5):  # the motion started, its clock running
            queue.reference(0.004, 0.004 * k, q0, leads)
    a, b = queues
    plan = a.plan_block(0.004, 50, leads)
    assert plan is not None and plan.count == 50
    assert (a.clock.tau, a.now) == (b.clock.tau, b.now)
    rows = [b.reference(0.004, 0.004 * k, q0, leads) for k in range(5, 25)]
    for j, (now, (cmd, pos)) in enumerate(rows):
        assert np.array_equal(plan.q[j, 0], now.q)
        assert np.array_equal(plan.q[j, 1], cmd.q) and np.array_equal(plan.qd[j, 1], cmd.qd)
        assert np.array_equal(plan.qdd[j, 1], cmd.qdd) and np.array_equal(plan.q[j, 2], pos.q)
    a.commit_block(plan, 20, 0.004 * 24)
    assert (a.clock.tau, a.clock.rate, a.now) == (b.clock.tau, b.clock.rate, b.now)
    nxt_a, nxt_b = (q.reference(0.004, 0.004 * 25, q0, leads) for q in (a, b))
    assert np.array_equal(nxt_a[0].q, nxt_b[0].q)
    assert np.array_equal(nxt_a[1][0].qdd, nxt_b[1][0].qdd)


def _term():
    from vrc.controller.motion import Termination

    return Termination()


@pytest.mark.parametrize("setup", ["steady", "override", "hold", "slewing"])
def test_many_clock_steps_at_once_are_the_clocks_own_steps(setup):
    import copy

    from vrc.controller.timescale import PathClock

    clock = PathClock()
    if setup == "override":
        clock.set_override(0.4)
    for _ in range(60):
        clock.advance(0.004)
    if setup == "hold":
        clock.hold()
    if setup == "slewing":
        clock.set_override(0.123456789)
    clock.tau = 1.2345678
    twin = copy.copy(clock)
    steps = [clock.advance(0.004) for _ in range(400)]
    taus, rates, dots = twin.advance_many(0.004, 400)
    assert taus.tolist() == [p.tau for p in steps]
    assert rates.tolist() == [p.rate for p in steps]
    assert dots.tolist() == [p.rate_dot for p in steps]
    assert (twin.tau, twin.rate, twin.rate_dot) == (clock.tau, clock.rate, clock.rate_dot)


def test_set_points_of_many_cycles_at_once_are_each_cycles_own():
    """The knot evaluation of a block (vectorized) is the per-cycle one row for row."""
    from vrc.controller.motion import _evaluate_few
    from vrc.controller.servo.knots import Knots

    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.004, 0.01, 12))
    knots = Knots(t, rng.normal(size=(12, 6)), rng.normal(size=(12, 6)),
                  rng.normal(size=(12, 6)))
    ts = [*sorted(rng.uniform(t[0] - 0.01, t[-1] + 0.01, 301).tolist()), *t[[0, 3, -1]]]
    block = _evaluate_few(knots, ts)
    for i in range(0, len(ts), 2):  # a bus cycle's two set-points, as reference() asks
        one = knots._evaluate_few(ts[i:i + 2])
        for a, b in zip(block, one, strict=True):
            assert np.array_equal(a[i:i + 2], b)


@pytest.mark.parametrize("robot", ["puma560", "planar2r"])
def test_tool_positions_at_once_are_pinocchios(robot):
    from vrc.controller.model import load_robot
    from vrc.controller.path_error import ToolPositions

    model = load_robot(robot)
    q = np.random.default_rng(3).uniform(-2.0, 2.0, (200, model.dof))
    many = ToolPositions.of(model)(q)
    one = np.array([model.fk(x)[:3, 3] for x in q])
    assert np.abs(many - one).max() < 1e-12


def test_a_blocks_largest_path_error_measures_only_the_cycles_that_can_matter():
    from vrc.controller.path_error import MARGIN_M, block_max_error

    rng = np.random.default_rng(5)
    exact = rng.uniform(0.0, 0.02, 300)
    exact[[40, 41, 200]] = [0.03, 0.03 - 0.2 * MARGIN_M, 0.03 - 5 * MARGIN_M]
    screen = exact + rng.uniform(-1e-15, 1e-15, 300)
    asked = []

    def measure(j):
        asked.append(j)
        return float(exact[j])

    for largest in (0.0, 0.01, 0.05):
        asked.clear()
        best, ok = block_max_error(largest, screen, measure)
        assert ok and best == max(largest, exact.max())
        assert sorted(asked) == ([40, 41] if largest < 0.03 else [40])
    # a screen that is off: every cycle measured, the figure still exact
    asked.clear()
    best, ok = block_max_error(0.0, screen + 1e-6, measure)
    assert not ok and best == exact.max() and len(asked) == 300
