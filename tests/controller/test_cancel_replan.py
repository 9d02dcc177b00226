"""CANCEL CURRENT with a motion queued behind the cancelled one.

The arm stops on the path of the cancelled motion (a fly-by chain here), so the next queued
motion, planned from the cancelled motion's end, must start from where the arm stopped: its
target is the same, its path begins at the stop. The oracles are physical: the joint reference
never moves faster than the joints' speed limits allow between two bus cycles (a re-plan from the
wrong start is a jump of tens of degrees), the full-fidelity drives track it without a
following-error fault, and the re-planned motion arrives at the same place as the first MOVE
to the same target.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from vrc.controller.motion import EntryState
from vrc.controller.unit import ControlUnit, RunOptions

PROGRAM = """PROGRAM cancel
VAR a, b, c : POSITION
BEGIN
  a := POS(550, -150, 400, 0, 180, 0, '')
  b := POS(550, 150, 400, 0, 180, 0, '')
  c := POS(450, 0, 550, 0, 180, 0, '')
  MOVE TO a
  $LIN_SPD := 0.4
  MOVEFLY LINEAR TO b ADVANCE
  MOVE LINEAR TO c ADVANCE
  MOVE {kind} TO a ADVANCE
  DELAY {delay}
  CANCEL CURRENT
  DELAY 3000
END cancel
"""


def _run(tmp_path: Path, fidelity: str, kind: str = "JOINT", delay: int = 300):
    program = tmp_path / "cancel.pdl"
    program.write_text(PROGRAM.format(kind=kind, delay=delay))
    trace = tmp_path / f"cancel-{fidelity}-{kind}.csv"
    options = RunOptions(program=program, trace=trace, fidelity=fidelity)
    unit = ControlUnit(options, write=lambda _line: None)
    unit.load(program, None)
    summary = unit.run()
    with trace.open() as f:
        rows = list(csv.DictReader(f))
    qd = np.array([[float(r[f"qd{j + 1}"]) for j in range(unit.robot.dof)] for r in rows])
    xyz = np.array([[float(r[k]) for k in ("x", "y", "z")] for r in rows])
    t = np.array([float(r["t"]) for r in rows])
    return unit, summary, t, qd, xyz


@pytest.mark.parametrize("fidelity", ["full", "ideal"])
def test_next_motion_starts_where_the_arm_stopped(tmp_path: Path, fidelity: str) -> None:
    unit, summary, t, qd, xyz = _run(tmp_path, fidelity)
    assert summary.status != "FAULT", summary.message
    assert summary.exit_code == 0, summary.message
    entries = unit.queue.entries()
    states = [e.state for e in entries]
    # MOVE TO a done; the fly-by chain b -> c cancelled; the queued MOVE TO a re-planned and done
    assert states[0] is EntryState.DONE
    assert EntryState.CANCELLED in states[1:3]
    assert states[-1] is EntryState.DONE
    # the reference moves no faster than the joints may (no jump at the re-planned start)
    dt = np.diff(t)[:, None]
    step = np.abs(np.diff(qd, axis=0))
    assert (step <= unit.robot.qd_max * dt * 1.01 + 1e-9).all(), step.max(axis=0)
    # the re-planned MOVE TO a ends where the first one did (the same target)
    first_end = entries[0].ended_at
    at_first = xyz[np.searchsorted(t, first_end)]
    assert np.abs(xyz[-1] - at_first).max() < 2e-3  # m, within the FINE tolerance of both
    # and it started from the stop: its segment begins where the cancelled chain stopped
    replanned = entries[-1]
    start_q = replanned.segment.sample(0.0).q
    k = np.searchsorted(t, replanned.started_at)
    assert np.abs(start_q - qd[k - 1]).max() < 1e-6


def test_a_linear_move_is_replanned_linear(tmp_path: Path) -> None:
    """The re-planned motion keeps its interpolation: a LINEAR move's TCP stays on the straight
    line from the stop to the target."""
    unit, summary, t, _qd, xyz = _run(tmp_path, "ideal", kind="LINEAR")
    assert summary.exit_code == 0, summary.message
    replanned = unit.queue.entries()[-1]
    assert replanned.state is EntryState.DONE
    inside = (t > replanned.started_at) & (t < replanned.ended_at)
    path = xyz[inside]
    start, end = path[0], path[-1]
    # no jump of the TCP anywhere (a start from the cancelled chain's end is one of 0.18 m; the
    # fastest joint move of this program covers under 20 mm per 4 ms cycle)
    assert np.linalg.norm(np.diff(xyz, axis=0), axis=1).max() < 0.02
    u = (end - start) / np.linalg.norm(end - start)
    off_line = path - start - np.outer((path - start) @ u, u)
    assert np.linalg.norm(off_line, axis=1).max() < 1e-4  # m


def test_cancel_before_the_chain_starts(tmp_path: Path) -> None:
    """CANCEL CURRENT right after the statements (the fly-by chain not started yet, the arm at
    rest at a): the next motion starts from a, and it is already at a, so nothing jumps."""
    unit, summary, t, qd, _xyz = _run(tmp_path, "full", delay=0)
    assert summary.exit_code == 0, summary.message
    dt = np.diff(t)[:, None]
    step = np.abs(np.diff(qd, axis=0))
    assert (step <= unit.robot.qd_max * dt * 1.01 + 1e-9).all()
