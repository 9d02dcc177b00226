"""What a warm server loads before it accepts: everything `vrc run` and `vrc check` would load
at their start, so that a forked child starts where a fresh process is after its start-up.

* the modules of both commands and of the control unit (numpy, Pinocchio, numba, canopen,
  python-can, ruckig, lark, the interpreter's AST classes);
* the PDL2 parser and checker, by checking a small program (lark's tables, the checker's
  tables — each built once per process);
* the drives' EDS, parsed (``vrc.drives.eds.load_od``, cached per process);
* the compiled kernels **that numba's cache already holds** for this source and CPU
  (:func:`vrc.controller.kernel_tier.is_cached`), loaded from it — never compiled here: that is
  the tiered start's background compiler's job (or the run's, with ``VRC_KERNELS=compiled``);
* numba's dispatch machinery and the run's lazily imported paths, by one short run of a tiny
  program per fidelity, on the compiled path where all its kernels were cached, else on the
  Python path (so that the warm-up itself never compiles). Its output goes to the log.

No thread is left running (a forked child would inherit their locks, not the threads).
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

SIX_LINES = "PROGRAM six\nVAR n : INTEGER\nBEGIN\n  n := 1\n  n := n + 1\nEND six\n"
#: the warm-up program: a few statements, one short move, a DELAY (the unit's whole cycle)
WARM_PROGRAM = ("PROGRAM warm\nVAR n : INTEGER\nBEGIN\n  n := 0\n  $TIMER[1] := 0\n"
                "  WHILE $TIMER[1] < 30 DO\n    n := n + 1\n  ENDWHILE\n  DELAY 20\n"
                "END warm\n")
#: node ids whose object dictionaries are parsed ahead (the built-in robots have up to 7 axes)
NODES = range(1, 9)


def warm_up(log: Callable[[str], None]) -> dict:
    """Load and warm (module docstring); what was loaded, for ``vrc server status``."""
    info: dict = {}
    t = time.perf_counter()
    import vrc.controller.commands.check
    import vrc.controller.commands.run  # noqa: F401
    from vrc.controller import unit  # noqa: F401

    info["imports_s"] = _since(t)
    t = time.perf_counter()
    from vrc.interpreter.api import check_source

    check_source(SIX_LINES, "six.pdl", frozenset())
    info["parser_s"] = _since(t)
    t = time.perf_counter()
    from vrc.drives import eds

    for node in NODES:
        eds.load_od(node)
    info["eds_s"] = _since(t)
    t = time.perf_counter()
    info["kernels"] = load_cached_kernels(log)
    info["kernels_s"] = _since(t)
    t = time.perf_counter()
    info["warm_runs"] = _warm_runs(info["kernels"], log)
    info["warm_runs_s"] = _since(t)
    if threading.active_count() != 1:
        log(f"warning: {threading.active_count()} threads after the warm-up")
    return info


def rehearse() -> None:
    """In a spare child, before its request: check :data:`SIX_LINES` once more (the warm-up's
    own check, so no new state), so that the pages a check writes — the refcounts of the
    parser's and checker's objects, the allocator's arenas — are the spare's own copies before
    the run needs them: in a fresh fork a 6-line `vrc check` takes ~870 copy-on-write faults
    (~8 ms here), after this ~10."""
    from vrc.interpreter.api import check_source

    check_source(SIX_LINES, "six.pdl", frozenset())


def _since(t: float) -> float:
    return round(time.perf_counter() - t, 3)


def laws() -> list[str]:
    """The ``--control`` values."""
    from vrc.controller.commands.choices import LAWS

    return list(LAWS)


def load_cached_kernels(log: Callable[[str], None]) -> dict[str, bool]:
    """Load from numba's cache every entry kernel of every law that is cached (never compile);
    law -> all of its kernels loaded."""
    from vrc.controller import kernel_tier
    from vrc.drives import kernel

    if not kernel.AVAILABLE:
        return {}
    loaded: dict[str, bool] = {}
    for law in laws():
        ok = True
        for dispatcher in kernel_tier.entry_kernels(law):
            ok = _load(dispatcher, log) and ok
        loaded[law] = ok
    return loaded


def refresh_kernels(log: Callable[[str], None]) -> tuple[bool, bool]:
    """Load what has been cached since (:func:`load_cached_kernels`); (every law's kernels
    are loaded — or numba is absent —, some were loaded by this call)."""
    before = _loaded_count()
    loaded = load_cached_kernels(log)
    return all(loaded.values()), _loaded_count() != before


def _loaded_count() -> int:
    """How many entry kernels (over all laws) have machine code in this process."""
    from vrc.controller import kernel_tier
    from vrc.drives import kernel

    if not kernel.AVAILABLE:
        return 0
    return sum(bool(d.overloads) for law in laws() for d in kernel_tier.entry_kernels(law))


def _load(dispatcher, log: Callable[[str], None]) -> bool:
    """Load ``dispatcher``'s cached machine code (numba's own cache-hit path of
    ``Dispatcher.compile``, without its fallback to compiling); True if it has code now."""
    from vrc.controller import kernel_tier

    if dispatcher.overloads:
        return True
    if not kernel_tier.is_cached(dispatcher):
        return False
    try:
        cache = dispatcher._cache
        codegen = dispatcher.targetctx.codegen()
        key = cache._index_key(None, codegen)
        for entry in cache._cache_file._load_index():
            if tuple(entry[1:]) != tuple(key[1:]):
                continue
            cres = cache.load_overload(entry[0], dispatcher.targetctx)
            if cres is None:
                continue
            if not cres.objectmode:
                dispatcher.targetctx.insert_user_function(cres.entry_point, cres.fndesc,
                                                          [cres.library])
            dispatcher.add_overload(cres)
    except Exception as exc:  # numba's internals moved: the run loads them itself
        log(f"kernel {getattr(dispatcher, '__name__', dispatcher)}: not loaded ({exc})")
        return False
    return bool(dispatcher.overloads)


def _warm_runs(loaded: dict[str, bool], log: Callable[[str], None]) -> list[str]:
    """One short `vrc run` of :data:`WARM_PROGRAM` per fidelity (decentralized law), compiled
    where its kernels were loaded, else on the Python path; its output to the log."""
    from vrc.controller import cli

    done = []
    saved = os.environ.get("VRC_KERNELS")
    compiled = loaded.get("decentralized", False)
    with tempfile.TemporaryDirectory(prefix="vrc-warm-") as tmp:
        program = Path(tmp) / "warm.pdl"
        program.write_text(WARM_PROGRAM)
        for fidelity in ("full", "ideal"):
            os.environ["VRC_KERNELS"] = "compiled" if compiled else "python"
            try:
                code = cli.main(["run", str(program), "--fidelity", fidelity, "--json"])
            except BaseException as exc:  # a warm-up must not keep the server from serving
                log(f"warm run ({fidelity}): {type(exc).__name__}: {exc}")
                continue
            finally:
                if saved is None:
                    os.environ.pop("VRC_KERNELS", None)
                else:
                    os.environ["VRC_KERNELS"] = saved
                sys.stdout.flush()
            done.append(f"{fidelity}:{'compiled' if compiled else 'python'}:{code}")
    return done
