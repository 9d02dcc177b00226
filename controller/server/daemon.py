"""The warm server's loop: accept on a Unix socket, hand each run to a forked child, report.

One thread, one ``selectors`` loop: the listening socket, every client connection, the channel
of each child (a socketpair, :mod:`.child`), and the wake-up fd of SIGCHLD. It never waits for a
child: a run is a process of its own, so several clients run at once.

**A spare child.** The fork (~10 ms for a process of this size, plus the child's set-up) is
kept off the clients' path: the server keeps one child forked ahead, prepared and waiting on its
channel (a *spare*); a request goes to it, and a new spare is forked once the loop has nothing
else to do (no event waiting, no child alive: the last one reaped). A request that finds no
spare (another run is in progress) gets a child forked for itself. A spare is forked only while
the server has a single thread; it is retired (SIGKILL) when the server stops and when the
kernels it would have inherited changed (:attr:`Server.refresh`), and it exits by itself when
its channel closes (the server gone, however).

A connection: the client's ``run`` frame with its fds → to a spare (request and fds on its
channel) → its ``S`` → ``started`` → (``signal`` frames, passed on to the child's process
group) → its ``X<status>`` once its fds are closed, or its reaping (a signal death, a crash) →
``exit`` with its code or signal. A client that goes away first (its connection closes) has its
run ended: SIGTERM, SIGKILL after :data:`KILL_GRACE_S`. Peers of another uid are refused
(SO_PEERCRED; the folder is 0700 as well).

The server exits after ``VRC_SERVER_IDLE_S`` (default 900 s) without a run, when its socket file
is removed or replaced, when its stamp no longer matches the files on disk, on SIGTERM/SIGHUP,
or on a ``stop`` frame — after the runs in progress ended, their clients still answered.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import os
import selectors
import signal
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable

from vrc.controller.server import child, protocol, spawn, stamp
from vrc.controller.server.protocol import Op

IDLE_ENV = "VRC_SERVER_IDLE_S"
IDLE_DEFAULT_S = 900.0
#: s between a client gone and SIGKILL of its run (after SIGTERM)
KILL_GRACE_S = 2.0
#: s between the checks of the socket file and of the stamp
CHECK_EVERY_S = 2.0
#: s without a new spare after one died unused (no fork loop when spares cannot live)
SPARE_BACKOFF_S = 2.0
_CRED = struct.Struct("3i")


def log(text: str) -> None:
    """One line in the server's log (its stderr)."""
    print(f"{time.strftime('%H:%M:%S')} [{os.getpid()}] {text}", file=sys.stderr, flush=True)


class _Conn:
    """A client connection and the run it asked for."""

    def __init__(self, sock: socket.socket):
        self.sock = sock
        self.buffer = bytearray()
        self.fds: list[int] = []
        self.pid: int | None = None
        self.channel: socket.socket | None = None  # to the child, until its EOF
        self.lines = bytearray()  # what the child said, not yet a whole line
        self.started = False
        self.reported = False  # its exit came on the channel (it is reaped later)
        self.closed = False
        self.argv: list[str] = []


class Server:
    """The accept/fork/reap loop of one socket (see the module docstring)."""

    def __init__(self, path: str, key: str, idle_s: float, env: dict[str, str],
                 warm_info: dict | None = None):
        self.path = path
        self.env = env  # as the server started (the stamp's environment part)
        #: called at the periodic checks until it returns (True, _) (None: nothing to
        #: refresh); (all loaded, something new loaded)
        self.refresh: Callable[[Callable[[str], None]], tuple[bool, bool]] | None = None
        #: what a spare does while it waits, to copy ahead the pages a run writes (None)
        self.rehearse: Callable[[], None] | None = None
        self.key = key
        self.idle_s = idle_s
        self.info = warm_info or {}
        self.sel = selectors.DefaultSelector()
        self.conns: dict[int, _Conn] = {}  # by socket fd
        self.children: dict[int, _Conn] = {}  # by pid
        self.spare: tuple[int, socket.socket] | None = None  # (pid, channel) of the spare
        self.retired: set[int] = set()  # spares killed, not reaped yet
        self.spare_at = 0.0  # monotonic s before which no spare is forked
        self.spares_forked = 0
        self.kill_at: dict[int, float] = {}  # pid -> monotonic s of its SIGKILL
        self.stopping = False
        self.served = 0
        self.started_at = time.time()
        self.last_active = time.monotonic()
        self.listener: socket.socket | None = None
        self.inode: tuple[int, int] | None = None
        self.wake_r, self.wake_w = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)

    # ---- set-up -------------------------------------------------------------------------
    def listen(self) -> bool:
        """Bind the socket (False: another server holds it)."""
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        if os.path.exists(self.path):
            probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                probe.connect(self.path)
                probe.close()
                sock.close()
                log("another server listens on this socket")
                return False
            except OSError:
                probe.close()
                with contextlib.suppress(OSError):
                    os.unlink(self.path)
        old = os.umask(0o177)
        try:
            sock.bind(self.path)
        except OSError as exc:
            log(f"cannot listen on {self.path}: {exc}")
            sock.close()
            return False
        finally:
            os.umask(old)
        sock.listen(64)
        sock.setblocking(False)
        st = os.stat(self.path)
        self.inode = (st.st_dev, st.st_ino)
        self.listener = sock
        self.sel.register(sock, selectors.EVENT_READ, "accept")
        self.sel.register(self.wake_r, selectors.EVENT_READ, "wake")
        signal.set_wakeup_fd(self.wake_w, warn_on_full_buffer=False)
        signal.signal(signal.SIGCHLD, _ignore)
        signal.signal(signal.SIGTERM, self._on_stop_signal)
        signal.signal(signal.SIGHUP, self._on_stop_signal)
        return True

    def _on_stop_signal(self, signum, frame) -> None:
        self.stopping = True

    # ---- the loop -----------------------------------------------------------------------
    def serve(self) -> int:
        """Run until a reason to exit (module docstring); 0."""
        next_check = time.monotonic() + CHECK_EVERY_S
        while True:
            now = time.monotonic()
            if self.stopping:
                self._stop_listening()
                if not self.children and not self.conns:
                    break
            if not self.children and not self.conns and now - self.last_active > self.idle_s:
                log("idle: exiting")
                break
            if now >= next_check:
                next_check = now + CHECK_EVERY_S
                self._check()
            wants_spare = self._wants_spare(now)
            wake_at = [next_check, *self.kill_at.values()]
            if self.spare is None and now < self.spare_at:
                wake_at.append(self.spare_at)  # (the spare's back-off ends)
            timeout = 0.0 if wants_spare else max(0.0, min(wake_at) - now)
            events = self.sel.select(timeout)
            for key, _events in events:
                if key.data == "accept":
                    self._accept()
                elif key.data == "wake":
                    with contextlib.suppress(OSError):
                        os.read(self.wake_r, 4096)
                elif isinstance(key.data, tuple) and key.data[0] == "child":
                    self._on_child(key.data[1])
                else:
                    self._on_readable(key.data)
            self._reap()
            self._kill_overdue()
            if wants_spare and not events:  # nothing else to do: the next run's child
                self._fork_spare()
        self._stop_listening()
        self._retire_spare(wait=True)
        return 0

    def _check(self) -> None:
        """Exit when the socket file is no longer ours or the stamp no longer matches."""
        if self.listener is None:
            return
        try:
            st = os.stat(self.path)
            ours = (st.st_dev, st.st_ino) == self.inode
        except OSError:
            ours = False
        if not ours:
            log("socket file removed or replaced: exiting")
            self.inode = None  # not ours to unlink
            self.stopping = True
            return
        if stamp.compute(self.env) != self.key:
            log("stamp changed (vrc files edited or reinstalled): exiting")
            self.stopping = True
            return
        # kernels a background compiler has cached since the warm-up: loaded now, so that the
        # children do not each load them (a spare forked before does not have them: retired)
        if self.refresh is not None and not self.conns:
            done, changed = self.refresh(log)
            if done:
                self.refresh = None
            if changed:
                self._retire_spare()

    def _stop_listening(self) -> None:
        self._retire_spare()
        if self.listener is None:
            return
        self.sel.unregister(self.listener)
        self.listener.close()
        self.listener = None
        if self.inode is not None:
            with contextlib.suppress(OSError):
                st = os.stat(self.path)
                if (st.st_dev, st.st_ino) == self.inode:
                    os.unlink(self.path)

    # ---- connections --------------------------------------------------------------------
    def _accept(self) -> None:
        while self.listener is not None:
            try:
                sock, _ = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                log(f"accept: {exc}")
                return
            _pid, uid, _gid = _CRED.unpack(sock.getsockopt(socket.SOL_SOCKET,
                                                           socket.SO_PEERCRED, _CRED.size))
            if uid != os.getuid():
                with contextlib.suppress(OSError):
                    protocol.send(sock, {"op": Op.REFUSED, "why": "another user"})
                sock.close()
                continue
            sock.setblocking(False)
            conn = _Conn(sock)
            self.conns[sock.fileno()] = conn
            self.sel.register(sock, selectors.EVENT_READ, conn)
            self.last_active = time.monotonic()

    def _on_readable(self, conn: _Conn) -> None:
        try:
            data, fds, _flags, _addr = socket.recv_fds(conn.sock, 65536, 8)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data, fds = b"", []
        conn.fds.extend(fds)
        if not data:
            self._client_gone(conn)
            return
        conn.buffer += data
        while True:
            try:
                message = protocol.split(conn.buffer)
            except protocol.ProtocolError as exc:
                log(f"client: {exc}")
                self._client_gone(conn)
                return
            if message is None:
                return
            self._on_message(conn, message)

    def _on_message(self, conn: _Conn, message: dict) -> None:
        op = message.get("op")
        if op == Op.RUN and conn.pid is None:
            self._start_run(conn, message)
        elif op == Op.SIGNAL and conn.pid is not None:
            self._signal(conn.pid, int(message.get("signum", 0)))
        elif op == Op.STATUS:
            self._reply(conn, self.status())
        elif op == Op.STOP:
            log("stop requested")
            self.stopping = True
            self._reply(conn, {"op": Op.STOP, "pid": os.getpid()})
        else:
            self._reply(conn, {"op": Op.REFUSED, "why": f"unexpected {op!r}"})
            self._close(conn)

    def status(self) -> dict:
        """What ``vrc server status`` shows of this server."""
        return {"op": Op.STATUS, "pid": os.getpid(), "stamp": self.key,
                "started": self.started_at, "served": self.served,
                "running": len(self.children), "pids": sorted(self.children),
                "spare": self.spare[0] if self.spare else None,
                "spares_forked": self.spares_forked, "idle_s": self.idle_s,
                "stopping": self.stopping, **self.info}

    def _reply(self, conn: _Conn, message: dict) -> None:
        try:
            conn.sock.setblocking(True)
            conn.sock.settimeout(5.0)
            protocol.send(conn.sock, message)
            conn.sock.setblocking(False)
        except OSError:
            pass

    def _start_run(self, conn: _Conn, request: dict) -> None:
        if (request.get("protocol") != stamp.PROTOCOL or len(conn.fds) != 3
                or self.stopping):
            self._reply(conn, {"op": Op.REFUSED, "why": "protocol, fds or stopping"})
            self._close(conn)
            return
        for _attempt in range(2):  # a spare that died meanwhile: once more, on a new child
            kid = self._take_spare() or self._fork()
            if kid is None:  # forking with threads would copy their locks
                self._reply(conn, {"op": Op.REFUSED, "why": "threads in the server"})
                self._close(conn)
                return
            pid, channel = kid
            try:
                channel.settimeout(5.0)
                protocol.send(channel, request, conn.fds)
                channel.setblocking(False)
                break
            except OSError as exc:
                log(f"child {pid}: cannot hand the run over ({exc})")
                self._kill_child(pid, channel)
        else:
            self._reply(conn, {"op": Op.REFUSED, "why": "no child took the run"})
            self._close(conn)
            return
        for fd in conn.fds:
            os.close(fd)
        conn.fds = []
        conn.pid = pid
        conn.channel = channel
        conn.argv = list(request.get("argv", []))
        self.children[pid] = conn
        self.served += 1
        self.sel.register(channel, selectors.EVENT_READ, ("child", conn))
        log(f"run {pid}: vrc {' '.join(conn.argv[:2])}")

    # ---- spares -------------------------------------------------------------------------
    def _fork(self, spare: bool = False) -> tuple[int, socket.socket] | None:
        """A new child, prepared and waiting for a request on its channel: (pid, the server's
        end of the channel); None when the server has other threads. A ``spare`` rehearses
        while it waits (:attr:`rehearse`)."""
        if threading.active_count() != 1:
            return None
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        own = [self.wake_r, self.wake_w, self.sel.fileno(), ours.fileno(), *self.conns,
               *(c.channel.fileno() for c in self.conns.values() if c.channel is not None),
               *(c.channel.fileno() for c in self.children.values() if c.channel is not None),
               *(fd for c in self.conns.values() for fd in c.fds)]
        if self.listener is not None:
            own.append(self.listener.fileno())
        if self.spare is not None:
            own.append(self.spare[1].fileno())
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            child.main(theirs.fileno(), own, self.rehearse if spare else None)
        theirs.close()
        return pid, ours

    def _wants_spare(self, now: float) -> bool:
        """Should the loop fork a spare when it has nothing else to do? Not while a child
        lives: on a busy 2-core host the fork's CPU (~10 ms) would come out of the run's wall
        time, or out of the client's exit while the child's teardown competes with it; once
        the child is reaped, the fork overlaps the next client's start instead."""
        return (self.spare is None and self.listener is not None and not self.stopping
                and now >= self.spare_at
                and not self.children)

    def _fork_spare(self) -> None:
        self.spare = self._fork(spare=True)
        if self.spare is not None:
            self.spares_forked += 1
        else:
            self.spare_at = time.monotonic() + SPARE_BACKOFF_S

    def _take_spare(self) -> tuple[int, socket.socket] | None:
        spare, self.spare = self.spare, None
        return spare

    def _retire_spare(self, wait: bool = False) -> None:
        """End the spare (it has run nothing); ``wait``: reap every retired one now."""
        spare, self.spare = self.spare, None
        if spare is not None:
            self._kill_child(*spare)
        if wait:
            for pid in list(self.retired):
                with contextlib.suppress(ChildProcessError):
                    os.waitpid(pid, 0)
                self.retired.discard(pid)

    def _kill_child(self, pid: int, channel: socket.socket) -> None:
        """SIGKILL a child that has no run (a spare), to be reaped."""
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
        channel.close()
        self.retired.add(pid)

    # ---- a child's channel --------------------------------------------------------------
    def _on_child(self, conn: _Conn) -> None:
        """What a child said: ``S`` the run starts, ``E<why>`` its set-up failed, ``X<status>``
        it exits with that status (its fds closed); EOF: it ended (before ``S``: its set-up
        failed)."""
        while conn.channel is not None:
            try:
                data = conn.channel.recv(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                data = b""
            if not data:
                self._end_channel(conn)
                return
            conn.lines += data
            while b"\n" in conn.lines:
                line, _, rest = bytes(conn.lines).partition(b"\n")
                conn.lines = bytearray(rest)
                self._on_line(conn, line)

    def _on_line(self, conn: _Conn, line: bytes) -> None:
        if line == b"S":
            if not conn.closed:
                conn.started = True
                self._reply(conn, {"op": Op.STARTED, "pid": conn.pid})
        elif line.startswith(b"E"):
            log(f"run {conn.pid}: {line[1:].decode(errors='replace')}")
        elif line[:1] == b"X" and line[1:].isdigit() and conn.started and not conn.reported:
            conn.reported = True
            code = int(line[1:])
            if not conn.closed:
                self._reply(conn, {"op": Op.EXIT, "code": code})
                log(f"run {conn.pid}: exit {code}")
            self._close(conn)

    def _end_channel(self, conn: _Conn) -> None:
        """The child's end of the channel closed (it exited, or is about to)."""
        self.sel.unregister(conn.channel)
        conn.channel.close()
        conn.channel = None
        if not conn.started and not conn.closed:
            log(f"run {conn.pid}: set-up failed; the client runs it in-process")
            self._reply(conn, {"op": Op.REFUSED, "why": "set-up failed"})

    def _signal(self, pid: int, signum: int) -> None:
        """A signal the client received, to its run (the process group, as a terminal sends
        it; SIGTERM to the process alone, as `kill` sends it)."""
        if not 0 < signum < signal.NSIG:
            return
        with contextlib.suppress(OSError):
            if signum == signal.SIGTERM:
                os.kill(pid, signum)
            else:
                os.killpg(pid, signum)

    def _client_gone(self, conn: _Conn) -> None:
        if conn.pid is not None and conn.pid in self.children:
            log(f"run {conn.pid}: client gone; ending it")
            with contextlib.suppress(OSError):
                os.killpg(conn.pid, signal.SIGTERM)
            self.kill_at[conn.pid] = time.monotonic() + KILL_GRACE_S
        self._close(conn)

    def _close(self, conn: _Conn) -> None:
        if conn.closed:
            return
        conn.closed = True
        with contextlib.suppress(KeyError, ValueError):
            self.sel.unregister(conn.sock)
        self.conns.pop(conn.sock.fileno(), None)
        conn.sock.close()
        for fd in conn.fds:
            with contextlib.suppress(OSError):
                os.close(fd)
        conn.fds = []

    # ---- children -----------------------------------------------------------------------
    def _reap(self) -> None:
        while self.children or self.spare or self.retired:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            self.retired.discard(pid)
            if self.spare is not None and pid == self.spare[0]:
                log(f"spare {pid} died unused ({status:#x})")
                self.spare[1].close()
                self.spare = None
                self.spare_at = time.monotonic() + SPARE_BACKOFF_S
                continue
            conn = self.children.pop(pid, None)
            self.kill_at.pop(pid, None)
            self.last_active = time.monotonic()
            if conn is None:
                continue
            if conn.channel is not None:
                self._on_child(conn)  # what it said before it ended (then its EOF)
            if conn.channel is not None:  # (a process it forked holds the channel open)
                self._end_channel(conn)
            if conn.started and not conn.closed:
                if os.WIFSIGNALED(status):
                    reply = {"op": Op.EXIT, "signal": os.WTERMSIG(status)}
                else:
                    reply = {"op": Op.EXIT, "code": os.waitstatus_to_exitcode(status)}
                self._reply(conn, reply)
                log(f"run {pid}: {reply}")
            self._close(conn)

    def _kill_overdue(self) -> None:
        now = time.monotonic()
        for pid, at in list(self.kill_at.items()):
            if now >= at:
                with contextlib.suppress(OSError):
                    os.killpg(pid, signal.SIGKILL)
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
                del self.kill_at[pid]


def _ignore(signum, frame) -> None:
    """SIGCHLD: only wakes the loop (the wake-up fd); the loop reaps."""


def idle_from_env() -> float:
    """``VRC_SERVER_IDLE_S`` (default :data:`IDLE_DEFAULT_S`; a bad value: the default)."""
    try:
        value = float(os.environ.get(IDLE_ENV, "") or IDLE_DEFAULT_S)
    except ValueError:
        return IDLE_DEFAULT_S
    return value if value > 0 else IDLE_DEFAULT_S


def main(argv: list[str] | None = None) -> int:
    """``python -m vrc.controller.server --socket PATH --stamp KEY``: warm up, then serve."""
    parser = argparse.ArgumentParser(prog="python -m vrc.controller.server")
    parser.add_argument("--socket", required=True)
    parser.add_argument("--stamp", required=True)
    args = parser.parse_args(argv)
    folder = os.path.dirname(args.socket)
    marker = spawn.starting_path(folder, args.stamp)
    try:
        os.chdir(folder)
        env = dict(os.environ)
        if stamp.compute(env) != args.stamp:
            log("stamp differs from the client's (files changed meanwhile): not starting")
            return 1
        from vrc.controller.server import warm

        gc.disable()
        t0 = time.perf_counter()
        info = warm.warm_up(log)
        info["warm_s"] = round(time.perf_counter() - t0, 3)
        gc.collect()
        gc.freeze()  # the children do not copy (or scan) what the warm-up built
        gc.enable()
        server = Server(args.socket, args.stamp, idle_from_env(), env, info)
        if not all(info["kernels"].values()):
            server.refresh = warm.refresh_kernels
        server.rehearse = warm.rehearse
        if not server.listen():
            log("not listening: exiting")
            return 0
        log(f"listening on {args.socket} (warm-up {info['warm_s']} s)")
    finally:
        with contextlib.suppress(OSError):
            os.unlink(marker)
    return server.serve()
