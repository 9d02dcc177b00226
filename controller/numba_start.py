"""numba's first start in a process, without the part a run does not need.

When numba's target context first loads (the first compiled kernel loaded from its cache),
``numba.np.arraymath`` asks at import whether BLAS is there for its ``np.dot`` family by
importing ``scipy.linalg.cython_blas`` — which imports the whole ``scipy.linalg`` package (and
with it ``numpy.testing``, ``unittest``, ``numpy.f2py``): about 0.2 s of every `vrc run` start
on a quiet 2-core machine, for an answer that only matters when numba compiles code calling
BLAS. vrc's kernels call none, and a run loads them from the cache.

:func:`skip_blas_probe` answers that question from the installed files instead (scipy's compiled
``cython_blas`` module exists), so ``arraymath`` records the same answer without the import;
numba's own linear-algebra code still imports scipy whenever it compiles something that needs it
(its ``ensure_blas`` is restored at once).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

__all__ = ["skip_blas_probe"]


def _scipy_blas_installed() -> bool:
    """scipy's compiled ``linalg.cython_blas`` module is installed (found without importing
    ``scipy.linalg``, whose import is what this module avoids)."""
    try:
        spec = importlib.util.find_spec("scipy")
    except (ImportError, ValueError):
        return False
    if spec is None or not spec.submodule_search_locations:
        return False
    return any(any((Path(root) / "linalg").glob("cython_blas*"))
               for root in spec.submodule_search_locations)


def skip_blas_probe() -> bool:
    """Load ``numba.np.arraymath`` with its BLAS probe answered from the installed files (call
    before the first compiled kernel is loaded); True if it did. Nothing happens when arraymath
    is already loaded, numba is missing or its layout is not the one known here, or scipy's BLAS
    module is not installed (then numba probes, and decides, as it always does)."""
    if "numba.np.arraymath" in sys.modules or not _scipy_blas_installed():
        return False
    try:
        import numba.np.linalg as linalg
    except ImportError:
        return False
    real = getattr(linalg, "ensure_blas", None)
    if real is None:
        return False

    def installed() -> None:
        """The probe's answer: present (ImportError would say absent)."""

    linalg.ensure_blas = installed
    try:
        import numba.np.arraymath as arraymath
    finally:
        linalg.ensure_blas = real
    arraymath.ensure_blas = real  # (it imported the name; any later use is numba's own)
    return bool(getattr(arraymath, "_HAVE_BLAS", False))
