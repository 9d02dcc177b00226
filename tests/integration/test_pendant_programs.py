"""The pendant loads several programs and activates them (`load`, `activate`)."""

from __future__ import annotations

from tests.integration.conftest import run_vrc

MAIN = "PROGRAM main NOHOLD\nBEGIN\n  WRITE LUN_CRT ('main runs', NL)\nEND main\n"
HELPER = ("PROGRAM helper NOHOLD\nVAR n : INTEGER EXPORTED FROM main\nBEGIN\n"
          "  WRITE LUN_CRT ('helper runs', NL)\nEND helper\n")


def test_pendant_loads_a_second_program_and_activates_it(tmp_path):
    (tmp_path / "main.pdl").write_text(MAIN)
    (tmp_path / "helper.pdl").write_text(HELPER)
    script = "load main.pdl\nload helper.pdl\nactivate helper\nwait 0.5\nquit\n"
    proc = run_vrc("pendant", cwd=tmp_path, stdin=script)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    out = proc.stdout
    assert "loaded main" in out and "loaded helper" in out and "activated helper" in out
    assert "helper runs" in out and "main runs" not in out  # only what was activated ran
