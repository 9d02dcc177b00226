"""The client side: hand a `vrc run` / `vrc check` over to a warm server, if one is listening.

Called first thing by the ``vrc`` console script (:func:`vrc.controller.cli.main` without an
argv). It imports only cheap stdlib modules (os, socket, struct, json, signal) and costs a few
ms: the compatibility stamp (a scandir of vrc's files), one connect, one frame.

The handover: argv, cwd, the full environment, umask and the fds 0/1/2 (SCM_RIGHTS), so that the
run's output goes straight to the user's terminal, pipe or file and a program reading the console
reads it. Signals the client receives (INT, TERM, HUP, QUIT, WINCH; TSTP stops both) are sent on
to the run; the run's exit code — or the signal that ended it, re-raised on the client — is the
client's. If anything fails before the server said the run started (no server, a stale socket,
another protocol, refused), :func:`handover` returns None and the caller runs in-process: a run
is never started twice. When the client dies, its connection closes and the server ends the run.

``VRC_SERVER``: ``auto`` (default) uses a server and, when none is listening, lets the in-process
run start one afterwards (:func:`start_after`); ``off`` never does either.
"""

from __future__ import annotations

import _signal as signal
import _socket
import contextlib
import os
import sys

from vrc.controller.server import protocol, stamp
from vrc.controller.server.protocol import Op

ENV = "VRC_SERVER"
#: the commands a server runs (the others are cheap or interactive: in-process)
COMMANDS = frozenset({"run", "check"})
#: the signals forwarded to the run
FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGWINCH)
#: s the client waits for the server's "started" before it gives up and runs in-process
START_TIMEOUT_S = 30.0
EXIT_LOST = 3


class Mode:
    """The values of ``VRC_SERVER`` (plain strings: the client does not import enum's users)."""

    AUTO = "auto"
    OFF = "off"


def mode(env=os.environ) -> str | None:
    """``VRC_SERVER`` (unset or empty: auto); None for a value that is neither."""
    text = env.get(ENV, "").strip().lower() or Mode.AUTO
    return text if text in (Mode.AUTO, Mode.OFF) else None


#: (folder, stamp) of a server the in-process run may start afterwards (set by handover)
_wanted: tuple[str, str] | None = None


def handover(sys_argv: list[str]) -> int | None:
    """Run ``sys_argv`` (``sys.argv`` of the ``vrc`` process) on a warm server; its exit code,
    or None: run in-process (then :func:`start_after` may start a server)."""
    global _wanted
    argv = sys_argv[1:]
    if not argv or argv[0] not in COMMANDS:
        return None
    chosen = mode()
    if chosen is None:
        print(f"vrc: error: {ENV}={os.environ.get(ENV)!r}: choose one of auto, off",
              file=sys.stderr)
        return 2
    if chosen == Mode.OFF:
        return None
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            return None  # a closed stdio fd: the fresh process's behaviour is in-process
    if not all(os.path.isabs(p) for p in sys.path):
        return None  # a cwd-relative sys.path (python -c): no server can match it
    where = stamp.folder()
    if not stamp.ensure_folder(where):
        return None
    key = stamp.compute()
    path = stamp.socket_path(where, key)
    if len(os.fsencode(path)) > stamp.MAX_SOCKET_PATH:
        return None  # too long for AF_UNIX: no server can listen there
    sock = _connect(path)
    if sock is None:
        _wanted = (where, key)
        return None
    try:
        return _Session(sock).run(argv, sys_argv)
    finally:
        sock.close()


def _connect(path: str):
    """A connected ``_socket.socket`` (None: no server listens on ``path``)."""
    sock = _socket.socket(_socket.AF_UNIX, _socket.SOCK_STREAM)
    try:
        sock.connect(path)
    except ConnectionRefusedError:  # a server that died: its socket is stale
        sock.close()
        with contextlib.suppress(OSError):
            os.unlink(path)
        return None
    except OSError:
        sock.close()
        return None
    return sock


class _Session:
    """One handed-over run: the request, the forwarded signals, the exit status."""

    def __init__(self, sock):
        self.sock = sock
        self.pid: int | None = None
        self.pending: list[int] = []
        self.previous: dict[int, object] = {}

    def run(self, argv: list[str], sys_argv: list[str]) -> int | None:
        umask = os.umask(0o022)
        os.umask(umask)
        request = {"op": Op.RUN, "protocol": stamp.PROTOCOL, "argv": argv,
                   "sys_argv": sys_argv, "cwd": os.getcwd(), "env": dict(os.environ),
                   "umask": umask}
        self._install()
        try:
            try:
                protocol.send(self.sock, request, [0, 1, 2])
                self.sock.settimeout(START_TIMEOUT_S)
                reader = protocol.Reader(self.sock)
                reply = reader.next()
            except (OSError, protocol.ProtocolError):
                reply = None
            if reply is None or reply.get("op") != Op.STARTED:
                return self._in_process()
            self.sock.settimeout(None)
            self.pid = int(reply["pid"])
            for signum in self.pending:
                self._forward(signum)
            self.pending.clear()
            try:
                reply = reader.next()
            except (OSError, protocol.ProtocolError):
                reply = None
        finally:
            self._restore()
        if reply is None or reply.get("op") != Op.EXIT:
            print("vrc: error: lost the connection to the vrc server during the run",
                  file=sys.stderr)
            return EXIT_LOST
        if reply.get("signal"):
            _die_by(int(reply["signal"]))
        return int(reply.get("code", 1))

    def _in_process(self) -> int | None:
        """Nothing ran on the server: the caller runs the command (unless it was interrupted
        meanwhile, which ends it as an interrupted in-process run would)."""
        self._restore()
        if signal.SIGINT in self.pending:
            print("vrc: interrupted", file=sys.stderr)
            return 130
        for signum in self.pending:
            if signum != signal.SIGWINCH:
                _die_by(signum)
        return None

    def _install(self) -> None:
        for signum in (*FORWARDED, signal.SIGTSTP):
            self.previous[signum] = signal.signal(signum, self._on_signal)

    def _restore(self) -> None:
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)
        self.previous.clear()

    def _on_signal(self, signum: int, frame) -> None:
        if self.pid is None:
            self.pending.append(signum)
        elif signum == signal.SIGTSTP:
            self._suspend()
        else:
            self._forward(signum)

    def _forward(self, signum: int) -> None:
        with contextlib.suppress(OSError):  # the server is gone; the reply loop says so
            protocol.send(self.sock, {"op": Op.SIGNAL, "signum": int(signum)})

    def _suspend(self) -> None:
        """Ctrl-Z: stop the run (SIGSTOP: it has no terminal to stop it), then this process;
        continue the run when this one is continued."""
        self._forward(signal.SIGSTOP)
        signal.signal(signal.SIGTSTP, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTSTP)
        signal.signal(signal.SIGTSTP, self._on_signal)  # (continued here)
        self._forward(signal.SIGCONT)


def _die_by(signum: int) -> None:
    """End this process by ``signum`` as the run ended (what a shell sees: 128 + signum)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)
    os._exit(128 + signum)  # a signal whose default is not to end the process


def start_after() -> None:
    """After an in-process `run`/`check` that found no server (``VRC_SERVER=auto``): start one,
    detached, for the next invocations. Silent (the run's stderr stays what it was)."""
    if _wanted is None:
        return
    from vrc.controller.server import spawn

    spawn.start(*_wanted)
