"""The forked child of a warm server: become the fresh `vrc` process the client would have been,
run the command in-process, exit as that process would.

A child is forked **ahead** of its request (a *spare*, :mod:`.daemon`): at its fork it does the
part of the set-up that no request decides — a session of its own (``os.setsid``: no
controlling terminal, so reading a terminal that is passed in raises no SIGTTIN; a process group
the server can signal), the server's fds closed, the signal dispositions of a fresh Python
process — and then blocks on its *channel* (a socketpair with the server) until the server sends
it a request with the client's fds, or closes the channel (the server stopped or retired it:
the spare exits, status 0, having run nothing). The rest of the set-up (any failure ends the
child before the command ran, and the client runs it in-process): the client's fds as 0/1/2
and ``sys.stdin``/``stdout``/``stderr`` rebuilt on them as the interpreter builds them at
start-up (encoding, errors, line buffering when a terminal, ``-u``), cwd, umask,
``os.environ`` and ``sys.argv``. Then ``S`` on the channel tells the server the run starts.

The end, as the interpreter's own shutdown: ``SystemExit`` codes as Python maps them, a
traceback and status 1 for an uncaught exception (the CLI catches every user error first),
non-daemon threads joined, atexit handlers run, stdout and stderr flushed (120 if that fails).
Then every fd but the channel is closed — a pipeline reading the run's output sees its EOF now,
as at a process's exit — and ``X<status>`` on the channel reports the exit status, so that the
server answers the client at once instead of after the kernel has torn down this ~230 MB
address space (~6 ms); then ``os._exit``. A run ended by a signal (an uncaught Ctrl-C re-raises
SIGINT, as CPython does) or a crash reports nothing: the server learns its end when it reaps it.

The channel's lines (child → server): ``S`` started, ``E<why>`` set-up failed, ``X<status>``
exited with that status.
"""

from __future__ import annotations

import atexit
import contextlib
import gc
import io
import os
import signal
import socket
import sys
import threading
import traceback
from collections.abc import Callable

from vrc.controller.server import protocol

#: the child's status when its set-up failed (never reported: the client runs in-process)
EXIT_SETUP_FAILED = 70
#: this interpreter's stdio buffering (False under ``-u`` / ``PYTHONUNBUFFERED``), read off the
#: stdout it built at start-up (``sys.flags`` does not say it)
_BUFFERED = not getattr(sys.__stdout__, "write_through", False)


def main(channel: int, close: list[int], rehearse: Callable[[], None] | None = None) -> None:
    """The whole life of a forked child (never returns): prepare, ``rehearse`` (a spare, while
    it waits: see :func:`vrc.controller.server.warm.rehearse`), wait for the request on
    ``channel``, become its process, run it, report and exit. ``close``: the server's fds."""
    status = EXIT_SETUP_FAILED
    try:
        try:
            prepare(close)
            if rehearse is not None:
                with contextlib.suppress(Exception):  # only a head start: the run does it all
                    rehearse()
            got = receive(channel)
            if got is None:  # retired unused (the server stopped or closed the channel)
                status = 0
                return
            request, fds = got
            become(request, fds)
            _say(channel, b"S")
        except BaseException as exc:  # why, on the channel instead of its S
            with contextlib.suppress(BaseException):
                _say(channel, f"E{type(exc).__name__}: {exc}".encode()[:512])
            return
        status = run(list(request["argv"]), channel)
    finally:
        os._exit(status)  # (never back into the server's loop, whatever was raised)


def prepare(close: list[int]) -> None:
    """The request-independent set-up, done at the fork: own session, the server's fds
    ``close`` closed, the signal dispositions of a fresh interpreter."""
    os.setsid()
    # what the server allocated since its own gc.freeze: the run's collections need not scan it
    # (nor write its pages, copies on write)
    gc.freeze()
    for fd in close:
        with contextlib.suppress(OSError):
            os.close(fd)
    signal.set_wakeup_fd(-1)
    for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGCHLD,
                   signal.SIGWINCH, signal.SIGTSTP, signal.SIGUSR1, signal.SIGUSR2):
        signal.signal(signum, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGPIPE, signal.SIG_IGN)  # as the interpreter sets them at start-up
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def receive(channel: int) -> tuple[dict, list[int]] | None:
    """Block until the server sends the request frame with the client's 3 fds on ``channel``;
    (request, fds), or None when the server closed the channel first."""
    sock = socket.socket(fileno=channel)
    fds: list[int] = []
    buffer = bytearray()
    try:
        while True:
            data, got, _flags, _addr = socket.recv_fds(sock, 65536, 3)
            fds.extend(got)
            if not data:
                for fd in fds:
                    os.close(fd)
                return None
            buffer += data
            message = protocol.split(buffer)
            if message is not None:
                if len(fds) != 3:
                    raise protocol.ProtocolError(f"{len(fds)} fds with the request")
                return message, fds
    finally:
        sock.detach()  # the fd stays open: the reports go on it


def become(request: dict, fds: list[int]) -> None:
    """Set the prepared child up as the fresh process of ``request`` (see the module
    docstring); fds ``fds`` become 0/1/2. Raises on failure."""
    for target, fd in enumerate(fds):
        os.dup2(fd, target, inheritable=True)
    for fd in set(fds) - {0, 1, 2}:
        os.close(fd)
    os.chdir(request["cwd"])
    os.umask(int(request["umask"]))
    os.environ.clear()
    os.environ.update(request["env"])
    sys.argv = list(request["sys_argv"])
    _rebuild_stdio()


def _say(channel: int, line: bytes) -> None:
    """One line to the server on the channel."""
    os.write(channel, line.replace(b"\n", b" ") + b"\n")


def _rebuild_stdio() -> None:
    """New ``sys.stdin/stdout/stderr`` on fds 0/1/2, built like CPython's ``create_stdio``:
    binary layer buffered unless ``-u``, newline ``"\\n"``, line buffering for a terminal and
    always for stderr, the encoding and error handlers this interpreter chose at start-up
    (the stamp makes that the client's: same locale and ``PYTHONIOENCODING``)."""
    old = (sys.__stdin__, sys.__stdout__, sys.__stderr__)
    buffered = _BUFFERED
    streams = []
    for fd, (mode, name) in enumerate((("r", "<stdin>"), ("w", "<stdout>"), ("w", "<stderr>"))):
        template = old[fd]
        encoding = getattr(template, "encoding", None) or "utf-8"
        errors = getattr(template, "errors", None) or ("backslashreplace" if fd == 2
                                                        else "strict")
        buf = open(fd, mode + "b", buffering=-1 if buffered or fd == 0 else 0,  # noqa: SIM115
                   closefd=False)
        raw = buf.raw if hasattr(buf, "raw") else buf
        raw.name = name
        tty = raw.isatty()
        text = io.TextIOWrapper(buf, encoding=encoding, errors=errors, newline="\n",
                                line_buffering=buffered and (tty or fd == 2),
                                write_through=not buffered)
        text.mode = mode
        streams.append(text)
    for stream in old:
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):
            pass
    sys.stdin, sys.stdout, sys.stderr = streams
    sys.__stdin__, sys.__stdout__, sys.__stderr__ = streams


def run(argv: list[str], channel: int | None = None) -> int:
    """Run ``vrc ARGV`` in this process (the CLI's in-process path) and shut down as the
    interpreter would; the exit status, reported on ``channel`` (if given) once every other fd
    is closed (:func:`report`)."""
    from vrc.controller import cli

    interrupted = False
    try:
        code = _status(cli.main(argv))
    except SystemExit as exc:
        code = _status(exc.code)
    except KeyboardInterrupt:
        traceback.print_exc()
        code, interrupted = 1, True
    except BaseException:
        sys.excepthook(*sys.exc_info())
        code = 1
    code = _shutdown(code)
    if interrupted:  # as CPython ends on an uncaught KeyboardInterrupt: by the signal itself
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    elif channel is not None:
        report(channel, code)
    return code


def report(channel: int, code: int) -> None:
    """The exit, told before it happens: signals blocked (the status is decided: nothing may
    raise between here and ``os._exit``), every fd but ``channel`` closed (what the readers of
    the run's output and files see at a process's exit), then ``X<code>``."""
    signal.pthread_sigmask(signal.SIG_BLOCK, signal.valid_signals())
    os.closerange(0, channel)
    os.closerange(channel + 1, _max_fd())
    with contextlib.suppress(OSError):
        _say(channel, b"X%d" % code)


def _max_fd() -> int:
    """One past the highest fd this process may have open."""
    try:
        return os.sysconf("SC_OPEN_MAX")
    except (OSError, ValueError):  # pragma: no cover - every Linux has it
        return 1 << 20


def _status(code) -> int:
    """The exit status CPython gives ``sys.exit(code)``."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    with contextlib.suppress(OSError, ValueError):
        print(code, file=sys.stderr)
    return 1


def _shutdown(code: int) -> int:
    """Join non-daemon threads, run atexit handlers, flush stdout then stderr."""
    shutdown = getattr(threading, "_shutdown", None)
    if shutdown is not None:
        try:
            shutdown()
        except BaseException:
            traceback.print_exc()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):
            if stream is sys.stdout:
                code = 120  # CPython's status when flushing stdout at exit fails
    return code
