"""The compatibility stamp of a warm server, and where its socket lives.

A child forked from the server must behave as a fresh `vrc` process would. What decides that
is fixed when a process starts and imports: the vrc source and data files, the interpreter
(``sys.executable``, ``sys.version``), the module search path (``sys.path``) and the
environment variables read at start-up or import time (:data:`ENV_PREFIXES`, :data:`ENV_NAMES`:
vrc's own ``VRC_*`` — e.g. ``VRC_NO_JIT`` and ``VRC_KERNELS`` —, numba's ``NUMBA_*`` read by
``numba.core.config`` at import, ``PYTHON*`` read by the interpreter, the BLAS/OpenMP thread
settings read when numpy loads OpenBLAS, the locale that fixes the stdio encoding, ``HOME`` and
the XDG folders numba's and matplotlib's caches derive from, ``TMPDIR`` that ``tempfile``
caches, ``TZ``, the dynamic loader's ``LD_*``). The stamp is a hash of all of them; it names
the socket, so a client only ever reaches a server whose stamp equals its own, and a server
whose files changed on disk (an edit, a reinstall) finds its stamp changed and exits.

stdlib only and cheap: the client computes it at every `vrc run` (a scandir of the package
folders, about 1 ms for 200 files).
"""

from __future__ import annotations

import os
import sys

#: bumped whenever the frames or the child's set-up change: old servers are not reached
PROTOCOL = 1
#: environment variables by prefix that a process reads when it starts or imports
ENV_PREFIXES = ("VRC_", "NUMBA_", "PYTHON", "OPENBLAS", "GOTO", "OMP_", "MKL_", "BLIS_",
                "LC_", "LD_")
#: ... and by name
ENV_NAMES = frozenset({"HOME", "LANG", "LANGUAGE", "TMPDIR", "TEMP", "TMP", "TZ",
                       "XDG_CACHE_HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_RUNTIME_DIR",
                       "MPLCONFIGDIR", "MPLBACKEND"})
#: read by the client alone (whether to hand over), so no part of the stamp
CLIENT_ONLY = frozenset({"VRC_SERVER"})
#: the import packages whose files are stamped (sub-packages may live in other folders)
PACKAGES = ("vrc", "vrc.controller", "vrc.drives", "vrc.interpreter", "vrc.planner")
#: file name endings skipped under the package folders (compiled or cache files)
_SKIP_SUFFIXES = (".pyc", ".nbi", ".nbc", ".lock")


def package_roots() -> list[str]:
    """The folders of :data:`PACKAGES` as imported by this interpreter, nested ones dropped
    (``controller/vrc_package`` lies inside ``controller/`` in the editable layout)."""
    import importlib.util

    roots = []
    for name in PACKAGES:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        if spec is not None and spec.submodule_search_locations:
            roots.extend(os.path.realpath(p) for p in spec.submodule_search_locations)
    roots = sorted(set(roots))
    return [r for r in roots if not any(r.startswith(o + os.sep) for o in roots if o != r)]


def _walk(folder: str, out: list) -> None:
    try:
        entries = os.scandir(folder)
    except OSError:
        return
    with entries:
        for entry in entries:
            name = entry.name
            if name.startswith(".") or name == "__pycache__" or name.endswith(_SKIP_SUFFIXES):
                continue
            try:
                if entry.is_dir():  # the directory entry's type: no stat call
                    _walk(entry.path, out)
                    continue
                st = entry.stat()
            except OSError:
                continue
            out.append(f"{entry.path}\0{st.st_size}\0{st.st_mtime_ns}")


def files_part(roots: list[str] | None = None) -> str:
    """Path, size and mtime (ns) of every file of the vrc packages, one per line, sorted."""
    lines: list[str] = []
    for root in package_roots() if roots is None else roots:
        _walk(root, lines)
    lines.sort()
    return "\n".join(lines)


def env_part(env: dict[str, str]) -> str:
    """The environment variables of ``env`` that a fresh process reads at start or import."""
    keep = sorted((k, v) for k, v in env.items()
                  if (k in ENV_NAMES or k.startswith(ENV_PREFIXES)) and k not in CLIENT_ONLY)
    return "\n".join(f"{k}={v}" for k, v in keep)


def compute(env: dict[str, str] | None = None, path: list[str] | None = None,
            roots: list[str] | None = None) -> str:
    """The stamp (24 hex digits) of this interpreter with environment ``env`` (default:
    ``os.environ``) and module path ``path`` (default: ``sys.path``)."""
    env = dict(os.environ) if env is None else env
    path = sys.path if path is None else path
    text = "\n\0".join((
        f"protocol {PROTOCOL}", sys.executable, sys.version, repr(list(path)),
        env_part(env), files_part(roots),
    ))
    return _digest(text.encode("utf-8", "surrogateescape"))


def _digest(data: bytes) -> str:
    try:  # the C module itself: hashlib would import OpenSSL's (a few ms)
        from _blake2 import blake2b
    except ImportError:  # pragma: no cover - an interpreter built without it
        from hashlib import blake2b
    return blake2b(data, digest_size=12).hexdigest()


def folder(env: dict[str, str] | None = None) -> str:
    """The per-user folder of the servers' sockets and logs (mode 0700): ``$XDG_RUNTIME_DIR/vrc``
    if that folder is set, else ``$XDG_CACHE_HOME/vrc/server`` (default ``~/.cache``)."""
    env = os.environ if env is None else env
    runtime = env.get("XDG_RUNTIME_DIR", "")
    if runtime and os.path.isabs(runtime) and os.path.isdir(runtime):
        return os.path.join(runtime, "vrc")
    cache = env.get("XDG_CACHE_HOME", "")
    if not (cache and os.path.isabs(cache)):
        cache = os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(cache, "vrc", "server")


def ensure_folder(path: str) -> bool:
    """Create ``path`` (0700) if missing; True if it is ours and closed to others (only then
    may a socket in it be trusted or created)."""
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        st = os.stat(path)
    except OSError:
        return False
    return st.st_uid == os.getuid() and not st.st_mode & 0o077


#: bytes of the longest path a Unix socket can be bound to (sun_path less its NUL, Linux)
MAX_SOCKET_PATH = 107


def socket_path(folder_path: str, stamp: str) -> str:
    """The server socket of ``stamp`` in ``folder_path``."""
    return os.path.join(folder_path, f"{stamp}.sock")
