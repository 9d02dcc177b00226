"""Our own PDL2 socket servers (programs/net) against our own Python clients, on loopback.

One `vrc run cell.pdl` (it loads stream_server, traj_server and text_server with
SYS_CALL('ML') and activates them) serves three ports at once; the clients are written from
the protocols documented in the programs' headers. Ports come from --port-offset (17xxx);
every wait is bounded; the assertions are about behaviour (what arrives, what moves), never
about timing.
"""

from __future__ import annotations

import shutil
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PROGRAMS = ROOT / "programs" / "net"
RECORD = struct.Struct("<i1s6f")  # stream_server: seq, status, 6 joints (29 bytes)
OFFSET = 16400  # ports 17604 (stream), 17605 (trajectories), 17606 (text)
DEADLINE_S = 60.0


def _connect(port: int, until: float) -> socket.socket:
    while True:
        try:
            return socket.create_connection(("127.0.0.1", port + OFFSET), timeout=10)
        except OSError:
            if time.monotonic() > until:
                raise
            time.sleep(0.1)


class Stream:
    """A client of stream_server: reads whole records."""

    def __init__(self, until: float):
        self.sock = _connect(1204, until)

    def record(self):
        data = b""
        while len(data) < RECORD.size:
            chunk = self.sock.recv(RECORD.size - len(data))
            assert chunk, "stream_server closed the connection"
            data += chunk
        seq, status, *joints = RECORD.unpack(data)
        return seq, status.decode(), joints

    def wait_status(self, status: str, until: float):
        while time.monotonic() < until:
            rec = self.record()
            if rec[1] == status:
                return rec
        raise AssertionError(f"status {status} never streamed")


def _trajectory(msg_id: int, points) -> bytes:
    return struct.pack("<i1si", msg_id, b"T", len(points)) + b"".join(
        struct.pack("<6f", *p) for p in points)


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    ud = tmp_path_factory.mktemp("ud")
    for f in PROGRAMS.glob("*.pdl"):
        shutil.copy(f, ud)
    err = open(ud / "stderr.txt", "w+")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(
        [sys.executable, "-m", "vrc", "run", str(ud / "cell.pdl"), "--until", "120",
         "--port-offset", str(OFFSET)], stdout=subprocess.PIPE, stderr=err, text=True)
    try:
        yield proc, ud / "stderr.txt"
    finally:
        proc.kill()
        proc.wait(timeout=10)
        err.close()


def test_session_reconnect_bad_clients_and_two_ports(cell):
    proc, stderr = cell
    until = time.monotonic() + DEADLINE_S
    stream = Stream(until)
    seq0, status, q0 = stream.record()
    assert status == "R"
    assert stream.record()[0] == seq0 + 1  # one record per WRITE, none split or merged

    # a full session: send a trajectory, see it executed in the stream, disconnect
    traj = _connect(1205, until)
    goal = [q0[0] + 15.0, q0[1] - 5.0, q0[2], q0[3], q0[4], q0[5]]
    traj.sendall(_trajectory(1, [[q0[0] + 5.0, *q0[1:]], goal]))
    stream.wait_status("M", until)
    _, _, q = stream.wait_status("S", until)
    assert q[0] == pytest.approx(goal[0], abs=0.5) and q[1] == pytest.approx(goal[1], abs=0.5)
    traj.close()

    # a client that disconnects in the middle of a message: trapped, the server accepts again
    half = _connect(1205, until)
    half.sendall(_trajectory(2, [goal, goal, goal])[:30])
    half.close()
    again = _connect(1205, until)
    back = [q0[0], q0[1], *q[2:]]
    again.sendall(_trajectory(3, [back]))
    stream.wait_status("M", until)
    _, _, q = stream.wait_status("S", until)
    assert q[0] == pytest.approx(back[0], abs=0.5)
    again.close()  # one client per port: the next one is accepted once this one has gone

    # the text server answers on its own port meanwhile (two programs, two ports)
    text = _connect(1206, until).makefile("rwb")
    text.write(b"N\n")
    text.flush()
    assert text.readline() == b"OK\n"
    text.write(b"J\nnonsense \x00\xff\n")
    text.flush()
    joints = [float(text.readline()) for _ in range(6)]
    assert joints[0] == pytest.approx(back[0], abs=0.5)
    assert text.readline().startswith(b"ERR nonsense")

    # garbage: 1000 points overflow traj_server's ARRAY[20]: a PDL2 error at its line, and
    # the other programs go on
    bad = _connect(1205, until)
    bad.sendall(_trajectory(4, [goal] * 1000))
    deadline = time.monotonic() + 20
    while "index 21 out of range" not in stderr.read_text() and time.monotonic() < deadline:
        stream.record()
    text_err = stderr.read_text()
    assert "traj_server.pdl:" in text_err and "index 21 out of range 1..20" in text_err
    assert "Traceback" not in text_err
    assert "paced to the wall clock" in text_err  # a socket is open: vrc says so
    seq1 = stream.record()[0]
    assert stream.record()[0] == seq1 + 1  # still streaming
    text.write(b"N\n")
    text.flush()
    assert text.readline() == b"OK\n"
    text.write(b"Q\n")
    text.flush()
    assert text.readline() == b"BYE\n"

    # the state client disconnects and reconnects: the streamer notices and accepts again
    last = stream.record()[0]
    stream.sock.close()
    stream = Stream(until)
    seq, status, _ = stream.record()
    assert seq > last and stream.record()[0] == seq + 1
    assert proc.poll() is None
