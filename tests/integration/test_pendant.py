"""A scripted pendant session (`vrc pendant < script`): jog, teach, run pack for one cycle,
force I/O, type PDL2 statements, record a lead-through program and play it back."""

from __future__ import annotations

import re
import shutil
import tomllib

import numpy as np
from vrc.controller.pendant.session import lead_through_program
from vrc.interpreter.api import check_source

from tests.integration.conftest import PROGRAMS, run_vrc

SCRIPT = """\
status
jog J1 +5
frame tool
jog Z -20
teach home
$DOUT[3] := ON
WRITE LUN_CRT ('hello from the pendant', NL)
run
wait cycles 1
hold
reset
io $DIN[7] on
io
record start lead 0.1
jog J2 +5
jog J3 -5
record stop
play lead.pdl
status
quit
"""


def _joints(status_line: str) -> np.ndarray:
    m = re.search(r"\| J ([-\d. ]+) \|", status_line)
    return np.array([float(v) for v in m.group(1).split()])


def test_scripted_session_jogs_teaches_runs_and_records(tmp_path):
    for f in ("pack.pdl", "pack.var", "pack.io.toml"):
        shutil.copy(PROGRAMS / f, tmp_path / f)
    proc = run_vrc("pendant", "--program", "pack.pdl", cwd=tmp_path, stdin=SCRIPT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    out = proc.stdout
    lines = out.splitlines()
    status = [ln for ln in lines if ln.startswith("drives ON")]
    # jog J1 +5 moved joint 1 by 5° (settled within the JNT_COARSE tolerance of 0.1°)
    j0, j1 = _joints(status[0]), _joints(status[1])
    assert abs((j1 - j0)[0] - 5.0) < 0.1 and np.abs((j1 - j0)[1:]).max() < 0.1
    # teach home stored the pose into the variable file, which still loads
    taught = re.search(r"taught home = POS\(([-\d.]+), ([-\d.]+), ([-\d.]+)", out)
    var = tomllib.loads((tmp_path / "pack.var").read_text())
    home = var["home"]["value"]
    np.testing.assert_allclose([home["x"], home["y"], home["z"]],
                               [float(v) for v in taught.groups()], atol=0.01)
    assert set(var) >= {"home", "feeder", "table", "discard"}
    assert "hello from the pendant" in out
    # one pack cycle, then hold and reset; forced input shown by `io`
    assert "running pack" in out
    assert "$DIN[7] = 1" in out and "$DOUT[3] = 1" in out
    # the lead-through program was written, checks clean, and played back to its last sample
    lead = (tmp_path / "lead.pdl").read_text()
    program, diags = check_source(lead, "lead.pdl")
    assert program is not None and not [d for d in diags if d.severity == "error"]
    assert "lead ended" in out
    last = re.findall(r"MOVE JOINT TO \{([^}]*)\}", lead)[-1]
    final = _joints(status[-1])
    np.testing.assert_allclose(final, [float(v) for v in last.split(",")], atol=0.1)


def test_lead_through_program_flies_through_the_samples():
    q = [np.radians([0, 10 * k, 0, 0, 0, 0]) for k in range(4)]
    text = lead_through_program("rec", [*q, q[-1]])
    moves = [ln.strip().split()[0] for ln in text.splitlines() if "TO {" in ln]
    assert moves == ["MOVE", "MOVEFLY", "MOVEFLY", "MOVE"]


def test_estop_stops_the_arm_and_reset_brings_the_drives_back():
    script = "jog J1 +5\nestop\nstatus\njog J1 +5\nreset\nstatus\ndrives off\nwait 0.5\n" \
             "drives on\njog J1 -5\nstatus\nquit\n"
    proc = run_vrc("pendant", stdin=script)
    assert proc.returncode == 1  # the jog while in E-STOP is refused (an error line)
    out = proc.stdout
    assert "E-STOP: emergency stop (pendant)" in out
    status = [ln for ln in out.splitlines() if ln.startswith("drives ")]
    assert "| E-STOP |" in status[1]
    assert "error:" in out.split("vrc> jog J1 +5")[2].split("vrc>")[0]
    assert "| READY |" in status[2]
    times = [float(t) for t in re.findall(r"\| t ([\d.]+)s \|", out)]
    assert times == sorted(times)  # the clock keeps running through reset and drives off/on
    j_start, j_end = _joints(status[0]), _joints(status[-1])
    assert abs(j_end[0] - (j_start[0] - 5.0)) < 0.2
