"""`--fidelity ideal`: the same interpreter, planner and control unit with a perfect servo. On
`pack`, the ideal and the full run differ only by the settling the full run measured: per move
to one cycle of the ideal servo (its 10 ms interpolation tick), and so per program cycle."""

from __future__ import annotations

import json

import numpy as np
import pytest
from vrc.controller.unit import ControlUnit, RunOptions

from tests.integration.conftest import PROGRAMS, run_vrc

PACK = PROGRAMS / "pack.pdl"


def _run(fidelity: str, cycles: int = 2):
    options = RunOptions(program=PACK, vars_file=PACK.with_suffix(".var"),
                         io_file=PROGRAMS / "pack.io.toml", cycles=cycles, fidelity=fidelity)
    unit = ControlUnit(options, write=lambda text: None)
    unit.load(PACK, options.vars_file)
    summary = unit.run()
    moves = [e for e in unit.queue.entries() if not np.isnan(e.ended_at)]
    return unit, summary, moves


@pytest.fixture(scope="module")
def runs():
    return _run("full"), _run("ideal")


def test_ideal_and_full_differ_by_the_measured_settling(runs):
    (_full, s_full, m_full), (ideal, s_ideal, m_ideal) = runs
    assert s_full.status == s_ideal.status == "STOPPED"
    assert s_ideal.fidelity == "ideal" and s_full.fidelity == "full"
    tick = ideal.cycle_s
    assert tick == pytest.approx(0.01)
    n = min(len(m_full), len(m_ideal))
    assert n >= 6
    settle = []
    for a, b in zip(m_full[:n], m_ideal[:n], strict=True):
        assert np.allclose(a.target_q, b.target_q)  # the same motions, in the same order
        s = a.ended_at - a.settle_started  # the settling the full run measured
        settle.append(s)
        d = (a.ended_at - a.started_at) - (b.ended_at - b.started_at)
        assert abs(d - s) <= tick + 1e-9, (a.id, d, s)
    assert max(settle) > tick  # settling is not negligible: the comparison has teeth
    # per program cycle: the difference is the sum of its moves' settling (one tick per move)
    per_cycle = len(m_full[:n]) // max(len(s_full.cycle_times_s), 1)
    for k, (cf, ci) in enumerate(zip(s_full.cycle_times_s, s_ideal.cycle_times_s, strict=True)):
        moves = settle[k * per_cycle:(k + 1) * per_cycle]
        assert abs((cf - ci) - sum(moves)) <= (len(moves) + 1) * tick + 1e-9


def test_the_ideal_summary_says_so_and_shows_no_tracking_error(runs):
    assert "ideal" in runs[1][1].to_text() and "ideal" not in runs[0][1].to_text()
    proc = run_vrc("run", str(PACK), "--cycles", "1", "--fidelity", "ideal", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["fidelity"] == "ideal"
    assert summary["bus_load_percent"] == 0.0
    assert max(summary["max_following_error_deg"]) == 0.0
    assert len(summary["cycle_times_s"]) == 1


def test_ideal_refuses_what_needs_the_bus(tmp_path):
    proc = run_vrc("run", str(PACK), "--fidelity", "ideal", "--inject", "drive:1@0.5")
    assert proc.returncode == 2
    assert "--inject" in proc.stderr and "ideal" in proc.stderr
