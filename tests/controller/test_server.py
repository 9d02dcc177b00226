"""The warm server (controller/server/): a run handed over to it is the run a fresh process
gives — stdout, stderr, exit code and trace file byte for byte (wall-clock figures masked) —,
signals reach it, a client that dies takes its run with it, and a server is only ever used by
clients of the same files and environment.

These tests start real servers (``vrc server start``) in a temporary ``XDG_RUNTIME_DIR`` and stop
them in the fixture's finalizer; every wait is bounded, nothing asserts wall time.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

VRC = str(Path(sys.executable).with_name("vrc"))
SIX = "PROGRAM six\nVAR n : INTEGER\nBEGIN\n  n := 1\n  n := n + 1\nEND six\n"
BAD = "PROGRAM bad\nBEGIN\n  n := 1\nEND bad\n"
MOVE = ("PROGRAM mv\nVAR n : INTEGER\nBEGIN\n  n := 0\n  WHILE n < 3 DO\n    n := n + 1\n"
        "    DELAY 10\n  ENDWHILE\nEND mv\n")
FOREVER = "PROGRAM forever\nBEGIN\n  WHILE TRUE DO\n    DELAY 100\n  ENDWHILE\nEND forever\n"
TIMEOUT = 180
#: wall-clock figures of a summary (they differ between any two runs)
_WALL = [re.compile(r'"wall_s": [0-9.e+-]+'), re.compile(r"wall [0-9.]+ s, [0-9.]+x")]

pytestmark = pytest.mark.skipif(not Path(VRC).exists(), reason="no vrc console script")


def _env(run_dir: Path, **extra: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "VRC_SERVER"}
    env.update(XDG_RUNTIME_DIR=str(run_dir), VRC_KERNELS="compiled", VRC_SERVER="auto")
    env.update(extra)
    return env


def _vrc(*argv: str, env: dict, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([VRC, *argv], env=env, cwd=cwd, capture_output=True,
                          timeout=TIMEOUT, check=False)


def _status(env: dict) -> list[dict]:
    proc = subprocess.run([VRC, "server", "status", "--json"], env=env, capture_output=True,
                          text=True, timeout=TIMEOUT, check=True)
    return json.loads(proc.stdout)["servers"]


def _mine(env: dict) -> dict | None:
    return next((s for s in _status(env) if s["this"]), None)


def _served(env: dict) -> int:
    server = _mine(env)
    return -1 if server is None else server["served"]


def _mask(data: bytes) -> bytes:
    text = data.decode("utf-8", "replace")
    for pattern in _WALL:
        text = pattern.sub("WALL", text)
    return text.encode()


def _wait(predicate, what: str, timeout_s: float = 150.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def short_dir():
    """A folder with a short path (a socket path must fit in 107 bytes; pytest's under xdist
    do not always)."""
    path = Path(tempfile.mkdtemp(prefix="vrc-t-", dir="/tmp"))
    os.chmod(path, 0o700)
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """A started server: (its environment, a work folder)."""
    root = tmp_path_factory.mktemp("server")
    run_dir = Path(tempfile.mkdtemp(prefix="vrc-t-", dir="/tmp"))
    os.chmod(run_dir, 0o700)
    work = root / "work"
    work.mkdir()
    env = _env(run_dir)
    all_envs = [env]
    start = subprocess.run([VRC, "server", "start"], env=env, capture_output=True, text=True,
                           timeout=TIMEOUT, check=False)
    assert start.returncode == 0, start.stderr
    yield env, work, all_envs
    for e in all_envs:
        pids = [s["pid"] for s in _status(e)]
        subprocess.run([VRC, "server", "stop", "--timeout", "20"], env=e, capture_output=True,
                       timeout=TIMEOUT, check=False)
        for pid in pids:  # a server that did not stop in time
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    shutil.rmtree(run_dir, ignore_errors=True)


CASES = {
    "check-ok": (["check", "six.pdl"], 0),
    "check-error": (["check", "bad.pdl"], 1),
    "bad-argument": (["run", "six.pdl", "--cycles", "zero"], 2),
    "run-ideal-trace": (["run", "mv.pdl", "--fidelity", "ideal", "--trace", "out/t.csv",
                         "--json"], 0),
    "run-fault-trace": (["run", "mv.pdl", "--until", "0.4", "--inject", "drive:3@0.05",
                         "--trace", "out/t.csv"], 3),
}


@pytest.mark.parametrize("case", CASES)
def test_warm_run_equals_the_in_process_run(served, case):
    env, work, _ = served
    argv, code = CASES[case]
    results = []
    for mode in ("off", "auto"):
        folder = work / f"{case}-{mode}"
        (folder / "out").mkdir(parents=True)
        for name, text in (("six.pdl", SIX), ("bad.pdl", BAD), ("mv.pdl", MOVE)):
            (folder / name).write_text(text)
        before = _served(env)
        proc = _vrc(*argv, env={**env, "VRC_SERVER": mode}, cwd=folder)  # cwd-relative paths
        after = _served(env)
        assert after == before + (mode == "auto"), "the warm run did not go to the server"
        trace = folder / "out" / "t.csv"
        results.append((proc.returncode, _mask(proc.stdout), _mask(proc.stderr),
                        trace.read_bytes() if trace.exists() else None))
    cold, warm = results
    assert cold[0] == code, cold[2]
    assert warm[0] == cold[0]
    assert warm[1] == cold[1]
    assert warm[2] == cold[2]
    assert warm[3] == cold[3]
    if "trace" in case:
        assert cold[3] and cold[3].count(b"\n") > 2


def test_a_different_environment_uses_a_different_server(served, tmp_path):
    env, _work, all_envs = served
    (tmp_path / "six.pdl").write_text(SIX)
    other = {**env, "VRC_KERNELS": "python"}
    all_envs.append(other)
    before = _served(env)
    proc = _vrc("check", "six.pdl", env=other, cwd=tmp_path)
    assert proc.returncode == 0
    assert _served(env) == before  # not the first server
    # ... and, in auto mode, that run started the other environment's own server
    _wait(lambda: _mine(other) is not None, "the other environment's server")
    assert _mine(other)["stamp"] != _mine(env)["stamp"]


def test_sigint_reaches_the_run_and_flushes_its_trace(served, tmp_path):
    env, _work, _ = served
    (tmp_path / "forever.pdl").write_text(FOREVER)
    before = _served(env)
    client = subprocess.Popen([VRC, "run", "forever.pdl", "--until", "100000", "--trace",
                               "t.csv"], env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE)
    try:
        _wait(lambda: _served(env) == before + 1 and (tmp_path / "t.csv").exists()
              and (tmp_path / "t.csv").stat().st_size > 0, "the run to start writing")
        client.send_signal(signal.SIGINT)
        out, _err = client.communicate(timeout=TIMEOUT)
    finally:
        client.kill()
    # as in a process of its own: Ctrl-C inside the run loop ends the run with its summary
    # (status INTERRUPTED, exit 0); before the loop, cli.main says "vrc: interrupted" (130)
    assert client.returncode == 0
    assert b"INTERRUPTED" in out
    rows = (tmp_path / "t.csv").read_bytes()
    assert rows.endswith(b"\n") and rows.count(b"\n") > 1  # whole rows, flushed


def test_a_killed_client_takes_its_run_with_it(served, tmp_path):
    env, _work, _ = served
    (tmp_path / "forever.pdl").write_text(FOREVER)
    client = subprocess.Popen([VRC, "run", "forever.pdl", "--until", "100000"], env=env,
                              cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        _wait(lambda: bool(_mine(env)["pids"]), "the run to start")
        (pid,) = _mine(env)["pids"]
        os.kill(pid, 0)  # the run's process exists
        client.kill()
        client.wait(timeout=TIMEOUT)
    finally:
        client.kill()

    def gone() -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        return False

    _wait(gone, "the run's process to end")
    _wait(lambda: not _mine(env)["pids"], "the server to reap it")


def test_two_clients_at_once_in_different_folders(served, tmp_path):
    env, _work, _ = served
    expected, clients = {}, {}
    for name, program in (("a", SIX), ("b", MOVE)):
        folder = tmp_path / name
        folder.mkdir()
        (folder / "p.pdl").write_text(program)
        expected[name] = _vrc("run", "p.pdl", "--fidelity", "ideal", "--json",
                              env={**env, "VRC_SERVER": "off"}, cwd=folder)
    before = _served(env)
    for name in expected:
        clients[name] = subprocess.Popen(
            [VRC, "run", "p.pdl", "--fidelity", "ideal", "--json"], env=env,
            cwd=tmp_path / name, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    for name, client in clients.items():
        out, err = client.communicate(timeout=TIMEOUT)
        assert client.returncode == 0, err
        assert _mask(out) == _mask(expected[name].stdout)
    assert _served(env) == before + 2


def test_without_a_server_the_run_is_in_process_and_starts_one(tmp_path, short_dir):
    run_dir = short_dir
    (tmp_path / "bad.pdl").write_text(BAD)
    env = _env(run_dir)
    try:
        cold = _vrc("check", "bad.pdl", env={**env, "VRC_SERVER": "off"}, cwd=tmp_path)
        auto = _vrc("check", "bad.pdl", env=env, cwd=tmp_path)
        assert (auto.returncode, auto.stdout, auto.stderr) == (cold.returncode, cold.stdout,
                                                              cold.stderr)
        assert cold.returncode == 1 and b"^" in cold.stdout  # the caret diagnostic
        _wait(lambda: _mine(env) is not None, "the server started after the in-process run")
        again = _vrc("check", "bad.pdl", env=env, cwd=tmp_path)
        assert (again.returncode, again.stdout, again.stderr) == (cold.returncode, cold.stdout,
                                                                 cold.stderr)
        assert _mine(env)["served"] == 1
    finally:
        subprocess.run([VRC, "server", "stop", "--timeout", "20"], env=env,
                       capture_output=True, timeout=TIMEOUT, check=False)


def test_an_edited_file_changes_the_stamp(tmp_path):
    from vrc.controller.server import stamp

    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "grammar.lark").write_text("start: 'a'\n")
    first = stamp.compute(env={}, path=["/p"], roots=[str(package)])
    assert stamp.compute(env={}, path=["/p"], roots=[str(package)]) == first
    (package / "sub" / "grammar.lark").write_text("start: 'b'\n")
    assert stamp.compute(env={}, path=["/p"], roots=[str(package)]) != first
    edited = stamp.compute(env={}, path=["/p"], roots=[str(package)])
    assert stamp.compute(env={"VRC_KERNELS": "python"}, path=["/p"],
                         roots=[str(package)]) != edited
    assert stamp.compute(env={"VRC_SERVER": "off", "PATH": "/x"}, path=["/p"],
                         roots=[str(package)]) == edited  # read by the client alone / never
    assert stamp.compute(env={}, path=["/q"], roots=[str(package)]) != edited


def test_a_server_whose_stamp_no_longer_matches_retires(tmp_path):
    """The periodic check of a server started for other files (as after an edit): it stops."""
    from vrc.controller.server import daemon

    server = daemon.Server(str(tmp_path / "s.sock"), "0" * 24, 60.0, dict(os.environ))
    assert server.listen()
    try:
        server._check()
        assert server.stopping
        assert server.serve() == 0  # returns at once: nothing runs
        assert not (tmp_path / "s.sock").exists()
    finally:
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGHUP, signal.SIG_DFL)


def test_a_server_whose_stamp_changed_takes_its_spare_with_it(tmp_path, monkeypatch):
    """The periodic check that retires a server (its files changed) ends its spare too, reaped
    before the server returns. (The spare is a fork of this test process, waiting on its
    channel; the server's rule of forking with one thread only is lifted for it.)"""
    from vrc.controller.server import daemon, stamp

    server = daemon.Server(str(tmp_path / "s.sock"), stamp.compute(), 60.0, dict(os.environ))
    assert server.listen()
    try:
        monkeypatch.setattr(daemon.threading, "active_count", lambda: 1)
        server._fork_spare()
        spare = server.status()["spare"]
        assert spare is not None and _alive(spare)
        server._check()
        assert not server.stopping and server.status()["spare"] == spare  # still its stamp
        server.key = "0" * 24  # as after an edit: the files' stamp is no longer the server's
        server._check()
        assert server.stopping
        assert server.serve() == 0
        assert not _alive(spare)  # killed and reaped (a zombie would still answer kill 0)
        assert server.status()["spare"] is None
    finally:
        if server.spare is not None:
            os.kill(server.spare[0], signal.SIGKILL)
            os.waitpid(server.spare[0], 0)
        signal.set_wakeup_fd(-1)
        for signum in (signal.SIGCHLD, signal.SIGTERM, signal.SIGHUP):
            signal.signal(signum, signal.SIG_DFL)


def test_a_server_whose_socket_file_is_removed_exits(tmp_path):
    """``rm`` of the socket is a way to stop a server: its periodic check sees it gone."""
    from vrc.controller.server import daemon, stamp

    server = daemon.Server(str(tmp_path / "s.sock"), stamp.compute(), 60.0, dict(os.environ))
    assert server.listen()
    try:
        server._check()
        assert not server.stopping  # its own, current stamp: it stays
        (tmp_path / "s.sock").unlink()
        server._check()
        assert server.stopping
        assert server.serve() == 0
    finally:
        signal.set_wakeup_fd(-1)
        for signum in (signal.SIGCHLD, signal.SIGTERM, signal.SIGHUP):
            signal.signal(signum, signal.SIG_DFL)


def test_a_socket_path_too_long_means_in_process_and_no_server(tmp_path, monkeypatch):
    from vrc.controller.server import client

    deep = tmp_path / ("d" * 60) / ("e" * 60)
    deep.mkdir(parents=True, mode=0o700)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(deep))
    monkeypatch.setenv("VRC_SERVER", "auto")
    monkeypatch.setattr(client, "_wanted", None)
    assert client.handover(["vrc", "check", "six.pdl"]) is None
    assert client._wanted is None  # nothing to start after the in-process run


def test_frames_carry_what_the_os_gives():
    """argv, environment and paths may hold bytes that are not UTF-8 (surrogate escapes)."""
    from vrc.controller.server import protocol

    message = {"op": protocol.Op.RUN, "env": {"A": os.fsdecode(b"x\xff")}, "argv": ["r", "ä"],
               "umask": 0o022, "code": None}
    buffer = bytearray(protocol.encode(message) + protocol.encode({"op": "exit", "code": 3}))
    assert protocol.split(buffer) == message
    assert os.fsencode(message["env"]["A"]) == b"x\xff"
    assert protocol.split(buffer) == {"op": "exit", "code": 3}
    assert protocol.split(buffer) is None and not buffer
    with pytest.raises(protocol.ProtocolError):
        protocol.split(bytearray(b"\x00\x00\x00\x02zz"))


# ---- the spare child and the exit reported before the child's teardown ------------------------

def _spare(env: dict) -> int:
    """The pid of the spare of this environment's server, once it has one."""
    _wait(lambda: (_mine(env) or {}).get("spare") is not None, "a spare child")
    return _mine(env)["spare"]


def _alive(pid: int) -> bool:
    """Is ``pid`` a process (a zombie counts: it is not reaped yet)?"""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _own_server(run_dir: Path) -> dict:
    env = _env(run_dir)
    start = subprocess.run([VRC, "server", "start"], env=env, capture_output=True, text=True,
                           timeout=TIMEOUT, check=False)
    assert start.returncode == 0, start.stderr
    return env


def test_a_run_goes_to_the_spare_forked_before_it_and_a_new_spare_follows(served, tmp_path):
    env, _work, _ = served
    (tmp_path / "forever.pdl").write_text(FOREVER)
    (tmp_path / "six.pdl").write_text(SIX)
    spare = _spare(env)
    forked = _mine(env)["spares_forked"]
    client = subprocess.Popen([VRC, "run", "forever.pdl", "--until", "100000", "--trace",
                               "t.csv"], env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE)
    try:
        _wait(lambda: bool(_mine(env)["pids"]), "the run to start")
        assert _mine(env)["pids"] == [spare]  # the process forked before the request ran it
        # no new spare while a run is in progress (its CPU would be the run's); a request
        # meanwhile gets a child forked for it
        before = _served(env)
        assert _vrc("check", "six.pdl", env=env, cwd=tmp_path).returncode == 0
        assert _served(env) == before + 1
        assert _mine(env)["spare"] is None and _mine(env)["spares_forked"] == forked
        _wait(lambda: (tmp_path / "t.csv").exists() and (tmp_path / "t.csv").stat().st_size,
              "the run loop")
        client.send_signal(signal.SIGINT)
        out, _err = client.communicate(timeout=TIMEOUT)
    finally:
        client.kill()
    assert client.returncode == 0 and b"INTERRUPTED" in out
    new = _spare(env)  # the runs over: the next one's spare
    assert new != spare and _mine(env)["spares_forked"] == forked + 1
    _wait(lambda: not _alive(spare), "the run's process to be reaped")
    assert new not in _mine(env)["pids"]  # a spare waits; it is not a run


def _drain(fd: int) -> tuple[bytes, bool]:
    """What the pipe ``fd`` holds now, and whether it is at EOF (no writer left)."""
    os.set_blocking(fd, False)
    chunks = []
    while True:
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:  # a writer still holds the pipe open
            return b"".join(chunks), False
        if not chunk:
            return b"".join(chunks), True
        chunks.append(chunk)


def _handed_over(argv: list[str], env: dict, cwd: Path) -> tuple[dict, bytes, bytes, bool]:
    """Be the client: hand ``vrc ARGV`` to the server with pipes as stdout and stderr whose
    write ends only the run holds; (the exit frame, stdout, stderr, both pipes at EOF the
    moment the exit frame came)."""
    from vrc.controller.server import protocol, stamp

    out_r, out_w = os.pipe()
    err_r, err_w = os.pipe()
    null = os.open(os.devnull, os.O_RDONLY)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.settimeout(TIMEOUT)
        sock.connect(_mine(env)["socket"])
        request = {"op": "run", "protocol": stamp.PROTOCOL, "argv": argv,
                   "sys_argv": [VRC, *argv], "cwd": str(cwd), "env": env, "umask": 0o022}
        protocol.send(sock, request, [null, out_w, err_w])
        for fd in (null, out_w, err_w):
            os.close(fd)
        reader = protocol.Reader(sock)
        assert reader.next()["op"] == "started"
        exit_frame = reader.next()
        (out, out_eof), (err, err_eof) = _drain(out_r), _drain(err_r)  # at once
        return exit_frame, out, err, out_eof and err_eof
    finally:
        sock.close()
        for fd in (null, out_r, out_w, err_r, err_w):
            with contextlib.suppress(OSError):
                os.close(fd)


@pytest.mark.parametrize("case", ["check-ok", "check-error", "bad-argument", "run-fault-trace"])
def test_when_the_exit_is_reported_the_run_has_closed_its_output(served, tmp_path, case):
    """The child reports its exit before its teardown but after closing its fds: when the
    client learns the exit (and ends), a `vrc ... | cat` pipeline is at EOF with everything
    the run wrote."""
    env, _work, _ = served
    argv, code = CASES[case]
    for name, text in (("six.pdl", SIX), ("bad.pdl", BAD), ("mv.pdl", MOVE)):
        (tmp_path / name).write_text(text)
    (tmp_path / "out").mkdir()
    cold = _vrc(*argv, env={**env, "VRC_SERVER": "off"}, cwd=tmp_path)
    exit_frame, out, err, eof = _handed_over(argv, env, tmp_path)
    assert cold.returncode == code
    assert exit_frame == {"op": "exit", "code": code}
    assert _mask(out) == _mask(cold.stdout) and _mask(err) == _mask(cold.stderr)
    assert eof, "a pipe of the run was still open when its exit was reported"


def test_a_run_killed_by_a_signal_ends_the_client_by_it(served, tmp_path):
    """SIGTERM (forwarded) kills the run as it kills a fresh process: the status comes from
    reaping it, and the client ends by the same signal."""
    env, _work, _ = served
    (tmp_path / "forever.pdl").write_text(FOREVER)
    codes = []
    for mode in ("off", "auto"):
        client = subprocess.Popen([VRC, "run", "forever.pdl", "--until", "100000", "--trace",
                                   f"{mode}.csv"], env={**env, "VRC_SERVER": mode},
                                  cwd=tmp_path, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        try:
            trace = tmp_path / f"{mode}.csv"
            _wait(lambda t=trace: t.exists() and t.stat().st_size > 0, "the run to start")
            client.send_signal(signal.SIGTERM)
            codes.append(client.wait(timeout=TIMEOUT))
        finally:
            client.kill()
    assert codes == [-signal.SIGTERM, -signal.SIGTERM]


def test_the_spare_ends_with_its_server_stopped_or_killed(short_dir):
    env = _own_server(short_dir)
    try:
        first = _mine(env)
        spare = _spare(env)
        stop = subprocess.run([VRC, "server", "stop"], env=env, capture_output=True,
                              timeout=TIMEOUT, check=False)
        assert stop.returncode == 0
        _wait(lambda: not _alive(first["pid"]), "the server to exit")
        assert not _alive(spare)  # reaped by the server before it exited
        # a server that cannot retire it (SIGKILL): the spare sees its channel close
        env = _own_server(short_dir)
        server, spare = _mine(env)["pid"], _spare(env)
        os.kill(server, signal.SIGKILL)
        _wait(lambda: not _alive(spare), "the spare to exit after its server")
    finally:
        subprocess.run([VRC, "server", "stop", "--timeout", "20"], env=env,
                       capture_output=True, timeout=TIMEOUT, check=False)


def test_a_server_does_not_keep_the_fds_its_starter_had(short_dir):
    """A pipe inherited by the process that starts the server (a make jobserver's, a shell's
    `3>`) is not the server's: once that process exited, the pipe is at EOF although the server
    (and its spare) live on."""
    env = _env(short_dir)
    r, w = os.pipe()
    try:
        start = subprocess.run([VRC, "server", "start"], env=env, capture_output=True,
                               pass_fds=(w,), timeout=TIMEOUT, check=False)
        os.close(w)
        assert start.returncode == 0, start.stderr
        assert _spare(env)
        os.set_blocking(r, False)
        assert os.read(r, 1) == b""  # EOF: no process holds the write end (else: raises)
    finally:
        os.close(r)
        with contextlib.suppress(OSError):
            os.close(w)
        subprocess.run([VRC, "server", "stop", "--timeout", "20"], env=env,
                       capture_output=True, timeout=TIMEOUT, check=False)
