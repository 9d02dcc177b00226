"""Start a warm server detached: its own session, no terminal, stdin from /dev/null, stdout and
stderr to a log file beside its socket, the module path and environment of the process that
starts it (the stamp is computed from both)."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time

from vrc.controller.server import stamp

#: s after which a ``.starting`` marker is taken for a start that died
STARTING_STALE_S = 120.0
_BOOT = ("import sys, json; sys.path[:] = json.loads(sys.argv[1]); "
         "from vrc.controller.server.daemon import main; sys.exit(main(sys.argv[2:]))")


def log_path(folder: str, key: str) -> str:
    """The log file of the server of ``key``."""
    return os.path.join(folder, f"{key}.log")


def starting_path(folder: str, key: str) -> str:
    """The marker that says a server of ``key`` is being started (removed once it listens)."""
    return os.path.join(folder, f"{key}.starting")


def start(folder: str, key: str) -> int | None:
    """Start the server of stamp ``key`` in ``folder`` unless one is starting; its pid."""
    marker = starting_path(folder, key)
    if _starting(marker):
        return None
    with contextlib.suppress(OSError):
        os.unlink(marker)  # stale: its server died warming up
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
    except OSError:
        return None  # another process won the race
    log = log_path(folder, key)
    argv = [sys.executable, "-c", _BOOT, json.dumps(sys.path), "--socket",
            stamp.socket_path(folder, key), "--stamp", key]
    actions = [
        (os.POSIX_SPAWN_OPEN, 0, os.devnull, os.O_RDONLY, 0),
        (os.POSIX_SPAWN_OPEN, 1, log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600),
        (os.POSIX_SPAWN_DUP2, 1, 2),
        *((os.POSIX_SPAWN_CLOSE, fd) for fd in _inherited_fds()),
    ]
    try:  # posix_spawn: vfork-like, cheap even from a process with numba's memory mapped
        pid = os.posix_spawn(sys.executable, argv, dict(os.environ), file_actions=actions,
                             setsid=True)
    except OSError:
        os.unlink(marker)
        return None
    with open(marker, "w") as f:  # (`vrc server stop` ends a server still warming up)
        f.write(f"{pid}\n")
    return pid


def _inherited_fds() -> list[int]:
    """This process's inheritable fds above 2 (a make jobserver's pipe, a shell's redirection):
    not the server's — it lives on, and would hold such a pipe open long after this process,
    and hand it to every run."""
    try:
        fds = [int(name) for name in os.listdir("/proc/self/fd")]
    except OSError:
        return []
    out = []
    for fd in fds:
        try:
            if fd > 2 and os.get_inheritable(fd):
                out.append(fd)
        except OSError:  # (the listing's own fd, closed by now)
            continue
    return out


def _server_pid(marker: str) -> int | None:
    """The pid in ``marker`` if that process is alive and is a vrc server."""
    try:
        with open(marker) as f:
            pid = int(f.read().split()[0])
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return pid if b"vrc.controller.server.daemon" in f.read() else None
    except (OSError, ValueError, IndexError):
        return None


def _starting(marker: str) -> bool:
    """Is a server of ``marker`` warming up (or being spawned this instant)?"""
    try:
        age = time.time() - os.stat(marker).st_mtime
    except OSError:
        return False
    if age > STARTING_STALE_S:
        return False
    return _server_pid(marker) is not None or age < 5.0  # (no pid written yet)


def starting_pids(folder: str) -> list[int]:
    """The servers still warming up in ``folder`` (from their markers)."""
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    pids = (_server_pid(os.path.join(folder, n)) for n in names if n.endswith(".starting"))
    return [pid for pid in pids if pid is not None]


def wait_listening(path: str, timeout_s: float = 60.0) -> bool:
    """Wait (polling, at most ``timeout_s``) until a server accepts on ``path``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.connect(path)
            return True
        except OSError:
            time.sleep(0.05)
        finally:
            sock.close()
    return False
