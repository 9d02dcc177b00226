"""The seed-000 programs of programs/ with their work cells, as `vrc run` runs them:

* transfer (--control cartesian): the straight MOVE LINEAR runs into the cell's ball; the arm
  keeps a positive clearance at every cycle of the trace and reaches the target; with the same
  program and a cell without the ball the path is straight;
* grind (--control hybrid): on the plate the sensed normal force tracks the cell's λ(t),
  including its step, and the tool stays on the plate's plane along the pass;
* circle2r (--robot planar2r --control hybrid): the tip stays on the seed's circle while
  pressing with λ(t);
* a bad cell file is an input-file error (exit 2) naming the field and the value.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from vrc.controller.trace import read_trace
from vrc.controller.unit import ControlUnit, RunOptions

from tests.integration.conftest import PROGRAMS, run_vrc


def _run(program, control, tmp_path, robot="puma560", cell=None):
    pdl = PROGRAMS / f"{program}.pdl"
    trace = tmp_path / f"{program}.csv"
    opts = RunOptions(program=pdl, robot=robot, control=control,
                      vars_file=pdl.with_suffix(".var"),
                      cell=cell or pdl.with_suffix(".cell.toml"), trace=trace)
    unit = ControlUnit(opts, write=lambda text: None)
    unit.load(pdl, opts.vars_file)
    summary = unit.run()
    assert summary.exit_code == 0, summary.message
    return unit, summary, read_trace(trace)


def test_transfer_avoids_the_ball_and_goes_straight_without_it(tmp_path):
    _, summary, trace = _run("transfer", "cartesian", tmp_path)
    clearance = trace["clearance_m"]
    assert np.all(np.isfinite(clearance)) and clearance.min() > 0.0  # every cycle
    assert "min clearance" in summary.task_report and "damped inverse" in summary.task_report
    place = np.array([0.737, 0.05, 0.70])
    tcp = np.column_stack([trace["x"], trace["y"], trace["z"]])
    np.testing.assert_allclose(tcp[-1], place, atol=5e-4)
    # the same program in a cell without the ball: straight along the line x = 737 mm
    empty = tmp_path / "empty.cell.toml"
    empty.write_text('[cell]\ndescription = "no obstacle"\n', encoding="utf-8")
    _, _, trace2 = _run("transfer", "cartesian", tmp_path, cell=empty)
    on_line = np.abs(trace2["y"] - (-0.35)) > 1e-3  # after the MOVE JOINT reached pick
    linear = (trace2["line"] == 11) & on_line
    assert linear.sum() > 500
    assert np.max(np.abs(trace2["x"][linear] - 0.737)) < 5e-4
    assert np.max(np.abs(trace2["z"][linear] - 0.700)) < 5e-4
    assert np.max(np.abs(trace["x"][trace["line"] == 11] - 0.737)) > 0.03  # it went around


def test_grind_pass_tracks_the_commanded_force(tmp_path):
    unit, _, trace = _run("grind", "hybrid", tmp_path)
    lam = unit.cell.contact
    f_n, z = trace["f_n"], trace["z"]
    pass_rows = trace["line"] == 15  # MOVE LINEAR TO finish
    touch = np.argmax(f_n > 0)  # first cycle in contact
    t_touch = trace["t"][touch]
    # λ(t) runs from the touch-down (to within the ENGAGE band of the approach)
    t = trace["t"] - t_touch
    steady = pass_rows & (t > 0.15) & (np.abs(t - 0.9) > 0.06)
    expected = np.array([lam.at(x) for x in t[steady]])
    err = f_n[steady] - expected
    assert steady.sum() > 600
    # (the largest errors, a few N, come as the pass stops: joint Coulomb friction at rest holds
    # part of the push until the force integral takes it up)
    assert np.sqrt(np.mean(err**2)) < 1.0 and np.abs(err).max() < 6.0
    assert {20.0, 40.0} <= {round(v) for v in expected}  # both sides of the step
    assert np.all(np.abs(z[pass_rows & (t > 0.05)] - 0.600) < 5e-4)  # on the plate
    # path error along the plate: the pass stays on its line x = 737 mm
    assert np.max(np.abs(trace["x"][pass_rows] - 0.737)) < 2e-4
    assert np.all(f_n[trace["line"] == 11] == 0)  # no contact on the joint move from home


def test_circle2r_stays_on_the_seeds_circle_while_pressing(tmp_path):
    unit, summary, trace = _run("circle2r", "hybrid", tmp_path, robot="planar2r")
    arc = trace["line"] == 12
    d = np.hypot(trace["x"] - 0.5, trace["y"]) - 0.25  # signed: > 0 off the disc
    f_n = trace["f_n"]
    contact = arc & (f_n > 0)
    assert contact.sum() > 0.8 * arc.sum()
    stiffness = unit.cell.contact_surface.stiffness
    # constraint error = penetration = f/k: sub-millimetre, and the force is physical
    np.testing.assert_allclose(-d[contact], f_n[contact] / stiffness, atol=1e-4)
    assert np.abs(d[contact]).max() < 1e-3
    assert f_n.max() > 35.0  # λ(t) rose to 40 N
    assert "force error" in summary.task_report


def test_bad_cell_file_is_an_input_error(tmp_path):
    shutil.copy(PROGRAMS / "transfer.pdl", tmp_path / "transfer.pdl")
    shutil.copy(PROGRAMS / "transfer.var", tmp_path / "transfer.var")
    (tmp_path / "transfer.cell.toml").write_text(
        '[[obstacle]]\nname = "ball"\nkind = "sphere"\ncenter = [0, 0, 0]\nradius = -40\n',
        encoding="utf-8")
    proc = run_vrc("run", str(tmp_path / "transfer.pdl"), "--control", "cartesian")
    assert proc.returncode == 2
    assert "obstacle[1].radius" in proc.stderr and "-40" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("control", ["hybrid"])
def test_hybrid_without_a_contact_table_is_refused(tmp_path, control):
    (tmp_path / "c.cell.toml").write_text("", encoding="utf-8")
    proc = run_vrc("run", str(PROGRAMS / "transfer.pdl"), "--control", control,
                   "--cell", str(tmp_path / "c.cell.toml"))
    assert proc.returncode == 2 and "[contact]" in proc.stderr


def test_task_laws_are_refused_on_the_five_bar():
    proc = run_vrc("run", str(PROGRAMS / "square5.pdl"), "--robot", "fivebar", "--control",
                   "cartesian")
    assert proc.returncode == 2 and "serial arms" in proc.stderr
    assert "Traceback" not in proc.stderr
