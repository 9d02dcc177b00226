"""`vrc server status|start|stop`: see, start and stop the warm servers of this user.

* ``status``: every server in the folder — pid, whether its stamp is this installation's and
  environment's (only such a one serves this shell), runs served, runs in progress, the pid of
  its spare child (forked ahead for the next run);
* ``start``: start the server of this installation and environment and wait until it listens
  (what ``VRC_SERVER=auto`` does after a cold run, without the run);
* ``stop``: stop them all (``--this``: only the one this shell would use); a server finishes
  the runs in progress first.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import sys
import time
from pathlib import Path

from vrc.controller.server import protocol, spawn, stamp
from vrc.controller.server.protocol import Op

HELP = "see, start and stop the warm servers that make `vrc run`/`vrc check` start fast"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=("status", "start", "stop"), help="%(choices)s")
    parser.add_argument("--this", action="store_true",
                        help="stop: only the server of this installation and environment")
    parser.add_argument("--json", action="store_true", help="status: one JSON object")
    parser.add_argument("--timeout", type=float, default=120.0, metavar="S",
                        help="start/stop: wait at most S seconds (default 120)")


def ask(path: str, message: dict, timeout_s: float = 5.0) -> dict | None:
    """One request to the server on ``path`` and its reply (None: no server answered)."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(timeout_s)
    try:
        sock.connect(path)
        protocol.send(sock, message)
        return protocol.Reader(sock).next()
    except (OSError, protocol.ProtocolError):
        return None
    finally:
        sock.close()


def sockets(folder: str) -> list[str]:
    """The server sockets in ``folder``."""
    try:
        return sorted(str(p) for p in Path(folder).glob("*.sock"))
    except OSError:
        return []


def start(timeout_s: float = 120.0) -> tuple[str, bool]:
    """Start (unless it listens already) the server this process's `vrc` would use and wait
    until it listens; (socket path, listening)."""
    where = stamp.folder()
    if not stamp.ensure_folder(where) or not all(os.path.isabs(p) for p in sys.path):
        return "", False  # (a cwd-relative sys.path, as under python -c: no client matches it)
    key = stamp.compute()
    path = stamp.socket_path(where, key)
    if len(os.fsencode(path)) > stamp.MAX_SOCKET_PATH:
        return path, False
    if ask(path, {"op": Op.STATUS}) is None:
        spawn.start(where, key)
    return path, spawn.wait_listening(path, timeout_s)


def stop(paths: list[str], timeout_s: float = 120.0) -> int:
    """Ask the servers on ``paths`` to stop and wait until their sockets are gone; how many."""
    stopped = 0
    for path in paths:
        if ask(path, {"op": Op.STOP}) is not None:
            stopped += 1
    deadline = time.monotonic() + timeout_s
    while any(os.path.exists(p) for p in paths) and time.monotonic() < deadline:
        time.sleep(0.05)
    return stopped


def execute(args: argparse.Namespace) -> int:
    where = stamp.folder()
    mine = stamp.socket_path(where, stamp.compute())
    if args.action == "start":
        path, ok = start(args.timeout)
        if not ok:
            where_log = f"log: {path[:-5]}.log" if path else "no usable folder or module path"
            print(f"vrc: error: the server did not start ({where_log})", file=sys.stderr)
            return 3
        print(f"vrc server listening on {path}")
        return 0
    if args.action == "stop":
        paths = [mine] if args.this else sockets(where)
        stopped = stop(paths, args.timeout)
        if not args.this:
            for pid in spawn.starting_pids(where):  # warming up, not listening yet
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGTERM)
                    stopped += 1
        print(f"stopped {stopped} vrc server(s)")
        return 0
    servers = []
    for path in sockets(where):
        reply = ask(path, {"op": Op.STATUS})
        if reply is not None:
            reply.pop("op", None)
            servers.append({"socket": path, "this": path == mine, **reply})
    if args.json:
        print(json.dumps({"folder": where, "servers": servers}))
        return 0
    if not servers:
        print(f"no vrc server running (folder {where})")
    for s in servers:
        age = time.time() - s.get("started", time.time())
        print(f"pid {s['pid']}: {'this installation' if s['this'] else 'other stamp'}, "
              f"up {age:.0f} s, {s.get('served', 0)} run(s) served, {s.get('running', 0)} "
              f"running, spare child {s.get('spare') or 'none'}, warm-up "
              f"{s.get('warm_s', '?')} s, socket {s['socket']}")
    return 0
