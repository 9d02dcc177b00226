"""`vrc bench process`: the figures a user feels, measured as a user runs them — `vrc` started as a
subprocess, wall time of the whole process (imports, start-up, run, summary).

* `vrc run programs/pack.pdl --cycles 10` with the decentralized and the computed-torque law, and
  `--fidelity ideal --cycles 100`: simulated s (from the JSON summary) per process wall s;
* `vrc check` of a 6-line program and `vrc --help`: process wall s;
* the polling program of issue 12 (``WHILE $TIMER[1] < 1000 DO n := n + 1 ENDWHILE``): simulated
  s per process wall s; and the same loop for 30 simulated s (``< 30000``), where the process
  floor (about 0.7 s of imports) no longer decides the figure;
* the first `vrc run pack --cycles 1` after a fresh install: numba's cache pointed at an empty
  folder (``NUMBA_CACHE_DIR``), as a user's first run finds it (the tiered start of
  controller/kernel_tier.py: drives and law in Python while a background process compiles; that
  compiler is stopped after the row), and beside it the same run compiling first
  (``VRC_KERNELS=compiled``), what the compile itself costs; every other row runs compiled;
* beside them: the polling program's in-process figure (simulated s per the summary's
  ``wall_s``, the time inside the control unit's run), the start-up of a run (process wall
  minus ``wall_s``: imports, parsing, building the robot and the servo) and the process floor
  (`python -c` importing what any run needs, then the full-fidelity stack), below which no
  process figure can go.

Every whole-process row is measured twice: **cold** (``VRC_SERVER=off``: a fresh process
imports and builds everything — the rows as they were before the warm server) and **warm**
(rows ending in ", warm server": a server of controller/server/ started and warmed before the
rows with ``vrc server start``, then the same subprocess command, which hands its run over to
a forked child of the server; the server is stopped after the rows). The first-run rows stay
cold (an empty numba cache, ``VRC_SERVER=off``). Beside the warm polling row, its split: the
summary's ``wall_s`` (the control unit's run) and the rest of the process wall (client,
hand-over, fork, command start-up, parsing, unit build; the drives' configuration is inside
``wall_s``).

The subprocesses run as a user's installation does: Python may cache its bytecode
(``PYTHONDONTWRITEBYTECODE`` is removed from their environment — a sandbox that sets it would
otherwise measure recompiling every vrc module at every start) and one warm-up run precedes the
timed ones. Medians of repeated runs (one each with ``quick``).
"""

from __future__ import annotations

import contextlib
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
#: what every run imports (the interpreter's parser, the robot model, the planner's laws)
FLOOR_IDEAL = "import numpy, pinocchio, ruckig, lark"
#: ... and what the full-fidelity stack adds (compiled drive kernels, the CANopen libraries)
FLOOR_FULL = FLOOR_IDEAL + ", numba, canopen, can"
POLL = ("PROGRAM poll\nVAR n : INTEGER\nBEGIN\n  n := 0\n  $TIMER[1] := 0\n"
        "  WHILE $TIMER[1] < {ms} DO\n    n := n + 1\n  ENDWHILE\nEND poll\n")


def _programs() -> Path:
    """The shipped example programs (the repository's ``programs/``)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "programs" / "pack.pdl"
        if candidate.is_file():
            return candidate.parent
    raise FileNotFoundError("programs/pack.pdl not found beside the installed package")


def _user_env(**extra: str) -> dict:
    """The environment of a user's shell: bytecode caching on (see the module docstring), no
    warm server (the cold rows; the warm ones pass ``VRC_SERVER=auto``)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["VRC_KERNELS"] = "compiled"  # the compiled runs (the first-run rows set their own)
    env["VRC_SERVER"] = "off"
    env.update(extra)
    return env


@contextlib.contextmanager
def _warm_server(env: dict):
    """A warm server for ``env`` (started and listening), stopped afterwards. Started the way
    the timed commands start (``python -m vrc.controller.cli``): same module path, same stamp."""
    cli = [sys.executable, "-m", "vrc.controller.cli", "server"]
    subprocess.run([*cli, "start"], env=env, check=True, capture_output=True, timeout=600)
    try:
        yield
    finally:
        subprocess.run([*cli, "stop", "--this"], env=env, check=False, capture_output=True,
                       timeout=600)


def _stop_background_compilers(cache: Path) -> None:
    """End the compilers a tiered first run left running in ``cache`` (controller/kernel_tier:
    their pid is in the lock): the rows after it are not to share the cores with them."""
    import signal

    for lock in cache.rglob("vrc-compiling-*.lock"):
        try:
            os.killpg(int(lock.read_text().split()[0]), signal.SIGTERM)
        except (OSError, ValueError, IndexError):
            continue


def _python(code: str) -> float:
    """Process wall s of `python -c CODE`."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=_user_env(), timeout=600,
                   capture_output=True)
    return time.perf_counter() - t0


def _vrc(*argv: str, env: dict | None = None) -> tuple[float, dict | None]:
    """Process wall s of `vrc ARGV` and its JSON summary (None if it printed none)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "vrc.controller.cli", *argv],
                          capture_output=True, text=True, check=False,
                          env=env if env is not None else _user_env(), timeout=1800)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0,):
        raise RuntimeError(f"vrc {' '.join(argv)} failed ({proc.returncode}): {proc.stderr}")
    try:
        return wall, json.loads(proc.stdout)
    except json.JSONDecodeError:
        return wall, None


def _runs(argv: tuple[str, ...], repeats: int, env: dict | None = None
          ) -> list[tuple[float, dict]]:
    """``repeats`` timed runs of `vrc ARGV --json` after one warm-up: (process wall, summary)."""
    _vrc(*argv, "--json", env=env)
    return [_vrc(*argv, "--json", env=env) for _ in range(repeats)]


def _ratio(runs: list[tuple[float, dict]]) -> float:
    """Median simulated s per process wall s."""
    return statistics.median(summary["simulated_s"] / wall for wall, summary in runs)


def _inner_ratio(runs: list[tuple[float, dict]]) -> float:
    """Median simulated s per wall s inside the control unit's run (the summary's wall_s)."""
    return statistics.median(summary["simulated_s"] / max(summary["wall_s"], 1e-3)
                             for _wall, summary in runs)


def _startup(runs: list[tuple[float, dict]]) -> float:
    """Median process wall s outside the run itself (imports, parsing, building)."""
    return statistics.median(wall - summary["wall_s"] for wall, summary in runs)


def _timed(fn, repeats: int) -> float:
    fn()  # warm-up: bytecode written, OS caches filled
    return statistics.median(fn() for _ in range(repeats))


def run(quick: bool = False) -> BenchReport:
    """Measure every figure; ``quick`` runs each once with fewer cycles (smoke test)."""
    repeats = 1 if quick else 3
    pack = str(_programs() / "pack.pdl")
    cycles = "1" if quick else "10"
    rows = []
    with tempfile.TemporaryDirectory(prefix="vrc-bench-") as tmp:
        six, poll = Path(tmp) / "six.pdl", Path(tmp) / "poll.pdl"
        poll30 = Path(tmp) / "poll30.pdl"
        six.write_text(SIX_LINES)
        poll.write_text(POLL.format(ms=1000))
        poll30.write_text(POLL.format(ms=3000 if quick else 30000))
        pack_runs = _runs(("run", pack, "--cycles", cycles), repeats)
        rows.append(BenchRow("pack --cycles 10, decentralized, process", _ratio(pack_runs),
                             "x", 15.0, Better.HIGHER))
        rows.append(BenchRow("pack --cycles 10, computed-torque, process", _ratio(_runs(
            ("run", pack, "--cycles", cycles, "--control", "computed-torque"), repeats)),
            "x", 10.0, Better.HIGHER))
        ideal_runs = _runs(("run", pack, "--cycles", "10" if quick else "100", "--fidelity",
                            "ideal"), repeats)
        rows.append(BenchRow("pack --cycles 100, --fidelity ideal, process", _ratio(ideal_runs),
                             "x", 200.0, Better.HIGHER))
        check = _timed(lambda: _vrc("check", str(six))[0], repeats + 2)
        rows.append(BenchRow("vrc check of a 6-line program, process", check, "s", 0.25))
        helps = _timed(lambda: _vrc("--help")[0], repeats + 2)
        rows.append(BenchRow("vrc --help, process", helps, "s"))
        poll_runs = _runs(("run", str(poll)), repeats)
        rows.append(BenchRow("polling program (1 s simulated), process", _ratio(poll_runs), "x",
                             10.0, Better.HIGHER))
        rows.append(BenchRow("polling program (1 s simulated), in-process", _inner_ratio(
            poll_runs), "x", 10.0, Better.HIGHER))
        # the same loop for 30 simulated s: the process floor amortized over a longer run
        poll30_runs = _runs(("run", str(poll30)), repeats)
        rows.append(BenchRow("polling program (30 s simulated), process", _ratio(poll30_runs),
                             "x", 10.0, Better.HIGHER))
        rows.append(BenchRow("polling program (30 s simulated), in-process", _inner_ratio(
            poll30_runs), "x", 10.0, Better.HIGHER))
        rows.append(BenchRow("start-up of a run (process wall - run wall), pack", _startup(
            pack_runs), "s"))
        rows.append(BenchRow("start-up of a run (process wall - run wall), ideal", _startup(
            ideal_runs), "s"))
        for what, code in (("python -c pass", "pass"),
                           ("import numpy", "import numpy"),
                           ("import numpy, pinocchio, ruckig, lark", FLOOR_IDEAL),
                           ("+ numba, canopen, python-can", FLOOR_FULL)):
            rows.append(BenchRow(f"process floor: {what}", _timed(lambda c=code: _python(c),
                                                                    repeats + 2), "s"))
        rows.extend(_warm_rows(pack, cycles, quick, repeats, six, poll, poll30))
        # As a user's first run finds it (VRC_KERNELS unset: the tiered start, drives in Python
        # while a background process compiles), then compiling first in the run itself.
        cache = Path(tmp) / "numba-cache"
        env = {**_user_env(NUMBA_CACHE_DIR=str(cache)), "VRC_KERNELS": "auto"}
        first = _vrc("run", pack, "--cycles", "1", "--json", env=env)[0]
        _stop_background_compilers(cache)
        rows.append(BenchRow("first pack --cycles 1 (empty numba cache), process", first, "s",
                             10.0))
        cold = Path(tmp) / "numba-cache-cold"
        env = {**_user_env(NUMBA_CACHE_DIR=str(cold)), "VRC_KERNELS": "compiled"}
        rows.append(BenchRow("same, compiling first (VRC_KERNELS=compiled), process",
                             _vrc("run", pack, "--cycles", "1", "--json", env=env)[0], "s"))
    notes = ("`vrc` run as a subprocess; wall of the whole process (imports, start-up, run); "
             "x = simulated s / process wall s; in-process = simulated s / the run's own wall; "
             "cold rows: VRC_SERVER=off (a fresh process); ', warm server' rows: the same "
             "command handed over to a started warm server (controller/server/); "
             "bytecode caching on, one warm-up run; medians")
    return BenchReport("process", tuple(rows), notes)


def _warm_rows(pack: str, cycles: str, quick: bool, repeats: int, six: Path, poll: Path,
               poll30: Path) -> list[BenchRow]:
    """The whole-process rows again, handed over to a warm server (started first)."""
    env = _user_env(VRC_SERVER="auto")
    rows = []
    suffix = ", process, warm server"
    with _warm_server(env):
        rows.append(BenchRow("pack --cycles 10, decentralized" + suffix, _ratio(_runs(
            ("run", pack, "--cycles", cycles), repeats, env)), "x", 15.0, Better.HIGHER))
        rows.append(BenchRow("pack --cycles 10, computed-torque" + suffix, _ratio(_runs(
            ("run", pack, "--cycles", cycles, "--control", "computed-torque"), repeats, env)),
            "x", 10.0, Better.HIGHER))
        rows.append(BenchRow("pack --cycles 100, --fidelity ideal" + suffix, _ratio(_runs(
            ("run", pack, "--cycles", "10" if quick else "100", "--fidelity", "ideal"),
            repeats, env)), "x", 200.0, Better.HIGHER))
        check = _timed(lambda: _vrc("check", str(six), env=env)[0], repeats + 2)
        rows.append(BenchRow("vrc check of a 6-line program" + suffix, check, "s", 0.25))
        poll_runs = _runs(("run", str(poll)), repeats + 2, env)
        rows.append(BenchRow("polling program (1 s simulated)" + suffix, _ratio(poll_runs),
                             "x", 10.0, Better.HIGHER))
        rows.append(BenchRow("  of which the run: drives on + simulation (wall_s)" + suffix,
                             statistics.median(summary["wall_s"] for _wall, summary in
                                               poll_runs), "s"))
        rows.append(BenchRow("  of which the rest: client, fork, parse, unit build" + suffix,
                             _startup(poll_runs), "s"))
        rows.append(BenchRow("polling program (30 s simulated)" + suffix, _ratio(_runs(
            ("run", str(poll30)), repeats, env)), "x", 10.0, Better.HIGHER))
    return rows
