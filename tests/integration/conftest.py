"""Shared helpers for whole-stack tests: small programs written to a temporary folder and the
`vrc` command run as a subprocess (so exit codes and stderr are what a user sees)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PROGRAMS = REPO / "programs"


def run_vrc(*argv: str, cwd: Path | None = None, stdin: str | None = None,
            timeout: float = 300) -> subprocess.CompletedProcess:
    """`vrc ARGV…` in a fresh interpreter; returns the completed process (text mode)."""
    return subprocess.run([sys.executable, "-m", "vrc.controller.cli", *argv], capture_output=True,
                          text=True, check=False, cwd=cwd, input=stdin, timeout=timeout)


LINE_PROGRAM = """PROGRAM {name}
VAR a, b : POSITION
BEGIN
  a := POS(550, -150, 400, 0, 180, 0, '')
  b := POS(550, 150, 400, 0, 180, 0, '')
  MOVE TO a
  $LIN_SPD := 0.2
  MOVE LINEAR TO b
  WRITE LUN_CRT ('at b', NL)
END {name}
"""


@pytest.fixture
def line_program(tmp_path: Path) -> Path:
    """A program that moves to a point, then LINEAR 300 mm along +y at 0.2 m/s."""
    path = tmp_path / "line.pdl"
    path.write_text(LINE_PROGRAM.format(name="line"))
    return path
