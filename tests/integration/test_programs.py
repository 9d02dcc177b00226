"""The example programs of programs/ on the whole stack, as `vrc run` runs them.

pack (the seed's program exactly as printed): three cycles; every taught position reached within
its $TERM_TYPE tolerance (measured TCP); hand and I/O events in order; good parts to the table,
bad parts to the discard bin; the summary has every field; the same with each control law.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from vrc.controller.model.euler import pose_from_pdl
from vrc.controller.servo import JOINT_LAWS
from vrc.controller.unit import ControlUnit, RunOptions

from tests.integration.conftest import PROGRAMS, run_vrc

SUMMARY_FIELDS = {"simulated_s", "cycle_times_s", "max_following_error_deg",
                  "max_tcp_path_error_mm", "peak_torque_nm", "torque_limit_nm",
                  "bus_load_percent", "exit_code", "status"}


def _taught(program: str) -> dict[str, np.ndarray]:
    data = tomllib.loads((PROGRAMS / f"{program}.var").read_text())
    out = {}
    for name, entry in data.items():
        if entry["type"] == "POSITION":
            v = entry["value"]
            out[name] = pose_from_pdl(v["x"], v["y"], v["z"], v["a"], v["e"], v["r"])
    return out


def _run_unit(program: str, control: str = "decentralized", cycles: int | None = None):
    pdl = PROGRAMS / f"{program}.pdl"
    opts = RunOptions(program=pdl, control=control, vars_file=pdl.with_suffix(".var"),
                      io_file=pdl.with_suffix(".io.toml"), cycles=cycles)
    unit = ControlUnit(opts, write=lambda text: None)
    unit.load(pdl, opts.vars_file)
    summary = unit.run()
    return unit, summary


def _name_of(pose: np.ndarray, taught: dict[str, np.ndarray]) -> str:
    for name, p in taught.items():
        if np.allclose(pose[:3, 3], p[:3, 3], atol=1e-9):
            return name
    raise AssertionError(f"motion to an untaught position {pose[:3, 3]}")


@pytest.mark.parametrize("control", [law.value for law in JOINT_LAWS])
def test_pack_three_cycles_with_each_control_law(control):
    unit, summary = _run_unit("pack", control, cycles=3)
    assert summary.exit_code == 0, summary.message
    assert len(summary.cycle_times_s) == 3
    taught = _taught("pack")
    entries = unit.queue.entries()
    targets = [_name_of(e.target_pose, taught) for e in entries]
    # good (DIN[2] OFF), bad, good: table, discard, table
    assert targets[:10] == ["home", "feeder", "table", "home", "feeder", "discard",
                            "home", "feeder", "table", "home"]
    # every motion terminated on the measured position within its tolerance ($TERM_TYPE COARSE,
    # 1 mm). PD + gravity has no integral action: under Coulomb friction it stops short by up
    # to F_c/K_P (several mm at the TCP), so its motions end by the $TOL_TOUT time-out instead.
    for e in entries[:9]:  # the 10th (home of cycle 4) is still moving when the run stops
        if control == "pd-gravity":
            assert e.settle_timed_out or e.arrival_error <= e.term.tolerance
            continue
        assert not e.settle_timed_out
        assert e.arrival_error <= e.term.tolerance + 1e-12
    # hands: open at home, close at the feeder, open at the drop, in that order
    hands = [(h.action.value, round(h.done_at, 3)) for h in unit.arm.actuations]
    actions = [a for a, _ in hands]
    assert actions[:7] == ["OPEN", "CLOSE", "OPEN", "OPEN", "CLOSE", "OPEN", "OPEN"]
    times = [t for _, t in hands]
    assert times == sorted(times)
    # feeder ready comes after the hand opened at home, and is taken back on CLOSE
    din1 = [(c.t, c.value) for c in unit.io.changes if c.signal == "$DIN[1]"]
    assert din1[0][1] is True and din1[1][1] is False
    first_open = next(t for a, t in hands if a == "OPEN")
    assert din1[0][0] == pytest.approx(first_open + 0.4, abs=0.011)
    unit.close()


def test_pack_json_summary_from_the_command_line():
    proc = run_vrc("run", str(PROGRAMS / "pack.pdl"), "--cycles", "3", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert set(summary) >= SUMMARY_FIELDS
    assert len(summary["cycle_times_s"]) == 3 and all(t > 1.0 for t in summary["cycle_times_s"])
    assert len(summary["max_following_error_deg"]) == 6
    assert 20.0 < summary["bus_load_percent"] < 70.0
    assert all(p <= lim * 1.0001 for p, lim in zip(summary["peak_torque_nm"],
                                                   summary["torque_limit_nm"], strict=True))


@pytest.mark.parametrize("program, expected", [
    ("pallet", "pallet complete:  6 parts"),
    ("weld", "seam welded"),
    ("sorter", "done: 3 parts"),
])
def test_example_program_runs_to_its_end(program, expected):
    proc = run_vrc("run", str(PROGRAMS / f"{program}.pdl"), "--json")
    assert proc.returncode == 0, proc.stderr
    assert expected in proc.stderr  # WRITE output goes to stderr with --json
    summary = json.loads(proc.stdout)
    assert summary["status"] == "ENDED"


def test_weld_seam_stays_on_its_line_and_arc_with_the_torch_on():
    unit, summary = _run_unit("weld", "feedforward")
    assert summary.exit_code == 0
    torch = [(c.t, c.value) for c in unit.io.changes if c.signal == "$DOUT[1]"]
    arc = [(c.t, c.value) for c in unit.io.changes if c.signal == "$DIN[5]"]
    assert [v for _, v in torch] == [True, False]
    assert arc[0][0] == pytest.approx(torch[0][0] + 0.05, abs=0.011)  # the scenario's rule
    assert summary.max_tcp_path_error_mm < 2.0
    unit.close()


def test_sorter_counts_edges_and_opens_the_gate_at_the_end_of_each_drop():
    unit, summary = _run_unit("sorter")
    assert summary.exit_code == 0
    gate_on = [c.t for c in unit.io.changes if c.signal == "$DOUT[2]" and c.value]
    drops = [e for e in unit.queue.entries()
             if np.allclose(e.target_pose[:3, 3], [0.4, 0.35, 0.45], atol=1e-9)]
    assert len(gate_on) == len(drops) == 3
    for t, e in zip(gate_on, drops, strict=True):
        assert t >= e.ended_at - 0.011  # AT END: when the motion has terminated
    unit.close()
