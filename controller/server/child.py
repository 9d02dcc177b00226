"""The forked child of a warm server: become the fresh `vrc` process the client would have been,
run the command in-process, exit as that process would.

Set-up, in order (any failure ends the child before the command ran, and the client runs it
in-process): a session of its own (``os.setsid``: no controlling terminal, so reading a terminal
that is passed in raises no SIGTTIN; a process group the server can signal), the server's fds
closed, the signal dispositions of a fresh Python process, the client's fds as 0/1/2 and
``sys.stdin``/``stdout``/``stderr`` rebuilt on them as the interpreter builds them at start-up
(encoding, errors, line buffering when a terminal, ``-u``), cwd, umask, ``os.environ`` and
``sys.argv``. Then one byte on ``ready`` tells the server the run starts.

The end, as the interpreter's own shutdown: ``SystemExit`` codes as Python maps them, a
traceback and status 1 for an uncaught exception (the CLI catches every user error first),
non-daemon threads joined, atexit handlers run, stdout and stderr flushed (120 if that fails),
``os._exit``.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import os
import signal
import sys
import threading
import traceback

#: the child's status when its set-up failed (never reported: the client runs in-process)
EXIT_SETUP_FAILED = 70
#: this interpreter's stdio buffering (False under ``-u`` / ``PYTHONUNBUFFERED``), read off the
#: stdout it built at start-up (``sys.flags`` does not say it)
_BUFFERED = not getattr(sys.__stdout__, "write_through", False)


def become(request: dict, fds: list[int], ready: int, close: list[int]) -> None:
    """Set the child up as the fresh process of ``request`` (see the module docstring); fds
    ``fds`` become 0/1/2, ``close`` are the server's own. Raises on failure."""
    os.setsid()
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
    os.write(ready, b"S")
    os.close(ready)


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


def run(argv: list[str]) -> int:
    """Run ``vrc ARGV`` in this process (the CLI's in-process path) and shut down as the
    interpreter would; the exit status."""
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
    return code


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
