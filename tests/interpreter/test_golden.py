"""Golden programs: expected console output, arm requests and I/O trace (fake ports).

Each golden program has its expectations in files beside it (golden/README.md): ``name.out``
(console), ``name.requests`` (arm-port calls) and ``name.io`` (port writes), compared line by
line after running the program's scenario below. The other tests add checks in the middle of
a run (ADVANCE, waiting) that the end-of-run files cannot express.
"""

from __future__ import annotations

import pytest
from golden_format import io_line, request_line
from pdl_helpers import GOLDEN, Rig
from vrc.interpreter.ports import Interpolation, MoveTarget
from vrc.interpreter.values import JointPos, Position
from vrc.interpreter.varfile import load_varfile


def _din(index: int, value: bool):
    return lambda r: r.io.set_input("$DIN", index, value)


# name -> (programs loaded, program activated, run until s, {step index: input change})
SCENARIOS = {
    "core": (("core",), "core", 1.0, {}),
    "cycles": (("cycles",), "cycles", 1.0,
               {15: _din(3, True), 30: _din(3, False), 35: _din(3, True), 40: _din(3, False),
                45: _din(3, True)}),
    "motion": (("motion",), "motion", 3.0, {}),
    # the pair of programs sharing a semaphore: sem_a activates sem_b
    "sem_a": (("sem_a", "sem_b"), "sem_a", 0.55, {}),
    # $DIN[1] (feeder ready) from the start; $DIN[2] (bad part) from 2.5 s: the first part
    # goes to the table, the second to the discard bin
    "pack": (("pack",), "pack", 4.6, {1: _din(1, True), 250: _din(2, True)}),
}


def _lines(path) -> list[str]:
    return path.read_text(encoding="latin-1").splitlines() if path.exists() else None


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_golden_program_matches_its_expectation_files(name):
    load, active, until, events = SCENARIOS[name]
    rig = Rig(*load)
    var = GOLDEN / f"{name}.var"
    if var.exists():
        load_varfile(var, rig.rt, name)
    rig.rt.activate(active)
    rig.run(until, events=events)
    assert rig.rt.idle or name == "pack"  # pack cycles forever
    assert rig.rt.errors == []
    assert rig.console == (GOLDEN / f"{name}.out").read_text(encoding="latin-1")
    assert [request_line(t, c) for t, c in rig.arm.timeline] == _lines(GOLDEN / f"{name}.requests")
    assert [io_line(e) for e in rig.io.trace] == _lines(GOLDEN / f"{name}.io")


def test_every_golden_program_has_a_scenario_and_expectation_files():
    programs = {p.stem for p in GOLDEN.glob("*.pdl")}
    assert programs - set(SCENARIOS) == {"sem_b"}  # run together with sem_a
    for name in SCENARIOS:
        for ext in ("out", "requests", "io"):
            assert (GOLDEN / f"{name}.{ext}").exists(), f"{name}.{ext}"


def test_core_statements_console_output():
    rig = Rig("core")
    rig.rt.activate("core")
    rig.run(1.0)
    assert rig.rt.idle
    assert rig.console == (GOLDEN / "core.out").read_text()


def test_cycle_after_initial_statements_exit_cycle_and_condition_edges():
    rig = Rig("cycles")
    rig.rt.activate("cycles")
    # rising edge of $DIN[3] at 0.15 s fires once; condition disables itself; the program
    # re-enables it at n = 4 (0.21 s), so the edge at 0.35 s fires again; falling edges do not.
    events = {15: lambda r: r.io.set_input("$DIN", 3, True),
              30: lambda r: r.io.set_input("$DIN", 3, False),
              35: lambda r: r.io.set_input("$DIN", 3, True),
              40: lambda r: r.io.set_input("$DIN", 3, False),
              45: lambda r: r.io.set_input("$DIN", 3, True)}
    rig.run(1.0, events=events)
    assert rig.console == ("init\niter 1 fired 0\niter 3 fired 0\niter 4 fired 1\n"
                           "iter 5 fired 1\niter 6 fired 2\n")
    assert [t[1:] for t in rig.io.trace] == [("$DOUT", 7, True), ("$DOUT", 7, True)]
    assert rig.rt.idle


def test_motion_requests_advance_waiting_with_condition_and_movefly():
    rig = Rig("motion", move_time=0.5)
    rig.rt.activate("motion")
    rig.run(0.05)
    # ADVANCE: the next statement ran while the first move is still running, and the second
    # MOVE (no ADVANCE) now waits for its termination.
    assert rig.console == "advanced TRUE\n"
    assert len(rig.arm.requests) == 2
    rig.run(3.0)
    reqs = rig.arm.requests
    assert [(r.interpolation, r.kind, r.fly, r.advance) for r in reqs] == [
        (Interpolation.LINEAR, MoveTarget.TO, False, True),
        (Interpolation.JOINT, MoveTarget.TO, False, False),
        (Interpolation.LINEAR, MoveTarget.TO, True, True),
        (Interpolation.JOINT, MoveTarget.TO, False, False),
    ]
    assert reqs[0].target == Position(100.0, 0.0, 500.0, 0.0, 90.0, 0.0, "")
    assert reqs[1].target.x == 200.0
    assert reqs[0].vars.lin_spd == 0.5 and reqs[1].vars.lin_spd == 0.2  # WITH is per move
    assert reqs[2].vars.lin_spd == 0.5
    assert reqs[1].conditions and reqs[1].conditions[0].number == 2
    assert reqs[3].target == JointPos((10.0, 20.0, 30.0, 0.0, 0.0, 0.0))
    assert "ended TRUE" in rig.console
    # AT END of move 2 (ends at 1.0 s: queued after move 1) set $DOUT[1]; PULSE 100 ms on $DOUT[2]
    douts = [(t, p, i, v) for t, p, i, v in rig.io.trace]
    assert douts[0][1:] == ("$DOUT", 1, True) and douts[0][0] == pytest.approx(1.0, abs=0.011)
    pulse = [d for d in douts if d[2] == 2]
    assert [d[3] for d in pulse] == [True, False]
    assert pulse[1][0] - pulse[0][0] == pytest.approx(0.1, abs=0.011)
    assert rig.rt.idle


def test_semaphores_between_two_programs():
    rig = Rig("sem_a", "sem_b")
    rig.rt.activate("sem_a")
    rig.run(0.05)
    assert rig.console == ""  # sem_a waits on s
    rig.run(0.5)
    assert rig.console == "a got 1\na got 2\n"
    assert rig.rt.idle
