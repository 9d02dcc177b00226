"""`vrc bench process`: the figures a user feels, measured as a user runs them — `vrc` started as a
subprocess, wall time of the whole process (imports, start-up, run, summary).

* `vrc run programs/pack.pdl --cycles 10` with the decentralized and the computed-torque law, and
  `--fidelity ideal --cycles 100`: simulated s (from the JSON summary) per process wall s;
* `vrc check` of a 6-line program and `vrc --help`: process wall s;
* the polling program of issue 12 (``WHILE $TIMER[1] < 1000 DO n := n + 1 ENDWHILE``): simulated
  s per process wall s;
* the first `vrc run pack --cycles 1` after a fresh install: numba's cache pointed at an empty
  folder (``NUMBA_CACHE_DIR``), so the hot path is compiled in that process.

Medians of repeated runs (one each with ``quick``).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vrc.controller.bench.report import BenchReport, BenchRow, Better

SIX_LINES = "PROGRAM six\nVAR n : INTEGER\nBEGIN\n  n := 1\n  n := n + 1\nEND six\n"
POLL = ("PROGRAM poll\nVAR n : INTEGER\nBEGIN\n  n := 0\n  $TIMER[1] := 0\n"
        "  WHILE $TIMER[1] < 1000 DO\n    n := n + 1\n  ENDWHILE\nEND poll\n")


def _programs() -> Path:
    """The shipped example programs (the repository's ``programs/``)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "programs" / "pack.pdl"
        if candidate.is_file():
            return candidate.parent
    raise FileNotFoundError("programs/pack.pdl not found beside the installed package")


def _vrc(*argv: str, env: dict | None = None) -> tuple[float, dict | None]:
    """Process wall s of `vrc ARGV` and its JSON summary (None if it printed none)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "vrc.controller.cli", *argv],
                          capture_output=True, text=True, check=False, env=env, timeout=1800)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0,):
        raise RuntimeError(f"vrc {' '.join(argv)} failed ({proc.returncode}): {proc.stderr}")
    try:
        return wall, json.loads(proc.stdout)
    except json.JSONDecodeError:
        return wall, None


def _ratio(argv: tuple[str, ...], repeats: int) -> float:
    ratios = []
    for _ in range(repeats):
        wall, summary = _vrc(*argv, "--json")
        ratios.append(summary["simulated_s"] / wall)
    return statistics.median(ratios)


def run(quick: bool = False) -> BenchReport:
    """Measure every figure; ``quick`` runs each once with fewer cycles (smoke test)."""
    repeats = 1 if quick else 3
    pack = str(_programs() / "pack.pdl")
    cycles = "1" if quick else "10"
    rows = []
    with tempfile.TemporaryDirectory(prefix="vrc-bench-") as tmp:
        six, poll = Path(tmp) / "six.pdl", Path(tmp) / "poll.pdl"
        six.write_text(SIX_LINES)
        poll.write_text(POLL)
        rows.append(BenchRow("pack --cycles 10, decentralized, process", _ratio(
            ("run", pack, "--cycles", cycles), repeats), "x", 15.0, Better.HIGHER))
        rows.append(BenchRow("pack --cycles 10, computed-torque, process", _ratio(
            ("run", pack, "--cycles", cycles, "--control", "computed-torque"), repeats),
            "x", 10.0, Better.HIGHER))
        rows.append(BenchRow("pack --cycles 100, --fidelity ideal, process", _ratio(
            ("run", pack, "--cycles", "10" if quick else "100", "--fidelity", "ideal"),
            repeats), "x", 200.0, Better.HIGHER))
        check = statistics.median(_vrc("check", str(six))[0] for _ in range(repeats + 2))
        rows.append(BenchRow("vrc check of a 6-line program, process", check, "s", 0.25))
        helps = statistics.median(_vrc("--help")[0] for _ in range(repeats + 2))
        rows.append(BenchRow("vrc --help, process", helps, "s"))
        rows.append(BenchRow("polling program (1 s simulated), process", _ratio(
            ("run", str(poll)), repeats), "x", 10.0, Better.HIGHER))
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba-cache"))
        first = _vrc("run", pack, "--cycles", "1", "--json", env=env)[0]
        rows.append(BenchRow("first pack --cycles 1 (empty numba cache), process", first, "s",
                             10.0))
    notes = ("`vrc` run as a subprocess; wall of the whole process (imports, start-up, run); "
             "x = simulated s / process wall s; medians")
    return BenchReport("process", tuple(rows), notes)
