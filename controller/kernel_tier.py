"""Tiered start of the compiled kernels: the first run after an install does not wait for numba.

numba compiles the drives' kernels on their first call (and a torque law's kernels with the law)
and caches the machine code next to the sources (or in ``NUMBA_CACHE_DIR``); a later process
loads it in a fraction of a second, but the first compile costs 10–15 s of CPU — longer than a
short run itself. So, like a tiered JIT, a run that finds the kernels it needs not cached yet
runs the drives and the laws on their pure-Python reference path (the same states to 1e-9 rad:
tests/integration/test_compiled_equivalence.py, tests/controller/test_law_kernels.py) and starts
one background process that compiles them into the cache for the runs after it.

``VRC_KERNELS`` chooses: ``auto`` (the default, as above), ``compiled`` (compile first, then run:
what the test suite sets, so that no result depends on what is cached) or ``python`` (never
compile). A real-time run compiles first whatever ``auto`` would say: its deadlines need the
compiled path.

Whether a kernel is cached is numba's own test: its cache index holds an entry for this source
file (stamp), this function's bytecode and this CPU (numba's ``magic_tuple``). That reads
numba's internal cache classes, so any surprise there counts as "cached" (the behaviour before
this module: compile in the run).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from enum import StrEnum
from pathlib import Path

from vrc.controller.errors import UsageError

ENV = "VRC_KERNELS"
#: s after which a background compile's lock is taken for abandoned (a crashed compiler)
LOCK_STALE_S = 600.0


class KernelMode(StrEnum):
    """The values of ``VRC_KERNELS``."""

    AUTO = "auto"
    COMPILED = "compiled"
    PYTHON = "python"


def mode_from_env() -> KernelMode:
    """``VRC_KERNELS`` (unset or empty: ``auto``); a bad value raises :class:`UsageError`."""
    text = os.environ.get(ENV, "").strip().lower() or KernelMode.AUTO.value
    try:
        return KernelMode(text)
    except ValueError:
        names = ", ".join(m.value for m in KernelMode)
        raise UsageError(f"{ENV}={os.environ.get(ENV)!r}: choose one of {names}") from None


def entry_kernels(law: str) -> list:
    """The compiled functions a lock-step run of ``law`` (a ``--control`` value) calls from
    Python: the drives' whole-cycle, held and step kernels, the block planner, and for the
    torque laws the fused torque loop and the law's own kernel (the functions they call are
    linked into them)."""
    from vrc.drives import kernel, plan

    kernels = [kernel.run_cycles, kernel.run_held, kernel.drive_step, plan.plan_cycles]
    if law in ("computed-torque", "pd-gravity"):
        from vrc.controller.servo import block_kernel, law_kernels

        kernels.append(block_kernel.torque_cycles)
        kernels.append(law_kernels.computed_torque if law == "computed-torque"
                       else law_kernels.pd_gravity_torque)
    elif law == "feedforward":
        from vrc.controller.servo import law_kernels

        kernels.append(law_kernels.feedforward_torque)
    return kernels


def is_cached(dispatcher) -> bool:
    """Does numba's cache hold machine code of ``dispatcher`` (an ``@njit(cache=True)``
    function) for its present source and this CPU? (Not compiled, not loaded by asking.)"""
    if getattr(dispatcher, "overloads", None):
        return True  # compiled or loaded in this process already
    try:
        cache = dispatcher._cache
        overloads = cache._cache_file._load_index()
        if not overloads:
            return False
        key = cache._index_key(None, dispatcher.targetctx.codegen())
        return any(tuple(k[1:]) == tuple(key[1:]) for k in overloads)
    except Exception:  # numba's internals moved: behave as before (compile in the run)
        return True


def cache_dir(dispatcher) -> Path | None:
    """The folder numba caches ``dispatcher`` in (None: unknown)."""
    try:
        return Path(dispatcher._cache._cache_path)
    except Exception:
        return None


def compile_first(law: str, realtime: bool = False) -> bool:
    """Should a run of ``law`` use the compiled kernels (compiling what is missing first)?
    False: run on the Python path; then :func:`start_background_compile` has been called.
    Without numba (or ``VRC_NO_JIT``) there is nothing to compile: False, no compiler."""
    from vrc.drives import kernel

    if not kernel.AVAILABLE:
        return False
    mode = mode_from_env()
    if mode is KernelMode.PYTHON:
        return False
    if mode is KernelMode.COMPILED or realtime:
        return True
    kernels = entry_kernels(law)
    if all(is_cached(k) for k in kernels):
        return True
    folder = cache_dir(kernels[0])
    if folder is None or not _writable(folder):
        return True  # the cache cannot be filled by anyone: compile here, as before
    start_background_compile(law, folder)
    return False


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK)


def lock_path(folder: Path, law: str) -> Path:
    """The file that says a background compile of ``law``'s kernels runs (its pid inside)."""
    return folder / f"vrc-compiling-{law}.lock"


def start_background_compile(law: str, folder: Path) -> int | None:
    """Start ``python -m vrc.controller.kernel_tier LAW`` detached (its own session, no
    terminal), unless one is already compiling for ``law``; returns its pid (None: one
    runs already). The child removes the lock when it ends."""
    lock = lock_path(folder, law)
    if _lock_held(lock):
        return None
    with contextlib.suppress(FileNotFoundError):
        lock.unlink()  # stale
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return None  # another run won the race
    child = subprocess.Popen(
        [sys.executable, "-m", "vrc.controller.kernel_tier", law, str(lock)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True, close_fds=True, env={**os.environ, ENV: KernelMode.COMPILED},
    )
    with os.fdopen(fd, "w") as f:
        f.write(f"{child.pid}\n")
    return child.pid


def _lock_held(lock: Path) -> bool:
    """A live process holds ``lock`` (written less than :data:`LOCK_STALE_S` ago)."""
    try:
        age = time.time() - lock.stat().st_mtime
        pid = int(lock.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        # being written this instant (no pid yet): held, unless it is old
        return lock.exists() and _age(lock) < 5.0
    if age > LOCK_STALE_S:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _age(path: Path) -> float:
    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return float("inf")


def warm_up(law: str) -> None:
    """Compile (into numba's cache) every kernel a lock-step run of ``law`` calls: the drives'
    start-up kernels, then a short servo run of ``law`` through its block path (puma560; the
    kernels' types do not depend on the robot)."""
    from vrc.controller.model import load_robot
    from vrc.controller.servo import ControlLaw, CycloidTrajectory
    from vrc.controller.sim import ServoSim, reference_scenario
    from vrc.drives import kernel

    kernel.warm_up()
    robot = load_robot("puma560")
    full = reference_scenario(robot, 0.5)
    reference = CycloidTrajectory(full.start, full.distance / 8, full.period / 8, dwell=0.0)
    sim = ServoSim(robot, ControlLaw.parse(law), compiled=True)
    try:
        sim.run(reference, extra_s=0.05)
    finally:
        sim.close()


def main(argv: list[str] | None = None) -> int:
    """The background compiler: ``python -m vrc.controller.kernel_tier LAW [LOCK]``."""
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: python -m vrc.controller.kernel_tier LAW [LOCK]", file=sys.stderr)
        return 2
    lock = Path(args[1]) if len(args) > 1 else None
    try:
        warm_up(args[0])
    finally:
        if lock is not None:
            with contextlib.suppress(OSError):
                lock.unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
