"""`vrc drives --bus socketcan:vcan0` in one process, a master written with the ``canopen``
package in another (this test): the master imports the EDS files the drives wrote, configures
the PDOs over SDO, enables all six axes of the puma560, runs a CSP motion with SYNC every 4 ms
and checks what it reads back against the robot model (not against the drives' code):

* at rest the torque actual value 0x6077 carries the gravity load g(q) of the pose;
* at constant speed the position loop lags by q̇ / K_P (the following error actual 0x60F4
  against the velocity actual 0x606C, K_P from the robot file), growing with speed;
* then the master stops its heartbeat: every axis stops (fault reaction: quick-stop ramp,
  FAULT, brake), each reports EMCY 0x8130.

The master is cyclic like a real one: per period it sends every RPDO, then the SYNC, and
tags the TPDOs that answer with the cycle number, so the motion's time base is the cycle
count. Natively the drives run on the wall clock; in the emulated guest (~18x slower than real
time) with ``--clock sync`` (one cycle period of plant per SYNC), so the physics is the same
however slow the host. Deadlines only bound a broken run.
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.vcan, pytest.mark.usefixtures("vcan0")]

GUEST = os.environ.get("VRC_VCAN_GUEST") == "1"
SLOW = 20.0 if GUEST else 2.0
ROBOT = "puma560"
NODES = list(range(1, 7))


def _readline(proc: subprocess.Popen, want: str, deadline_s: float) -> list[str]:
    """stdout lines of ``proc`` up to the first containing ``want``."""
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    lines, buf = [], b""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if not sel.select(timeout=0.5):
            if proc.poll() is not None:
                break
            continue
        chunk = os.read(proc.stdout.fileno(), 65536)
        if not chunk:
            break
        buf += chunk
        *complete, buf = buf.split(b"\n")
        for raw in complete:
            lines.append(raw.decode())
            if want in lines[-1]:
                sel.close()
                return lines
    sel.close()
    err = proc.stderr.read().decode() if proc.poll() is not None else ""
    raise AssertionError(f"no {want!r} from vrc drives: {lines} {err}")


@pytest.fixture
def drives_process(vcan0: str, artifacts: Path, tmp_path: Path):
    """`vrc drives` on vcan0 as its own process; yields (process, EDS folder)."""
    eds = tmp_path / "eds"
    cmd = [sys.executable, "-m", "vrc", "drives", "--robot", ROBOT, "--bus", f"socketcan:{vcan0}",
           "--eds-out", str(eds), "--trace", str(artifacts / "drives-trace.csv"),
           # a Python master on a busy (or emulated) host keeps 4 ms only roughly
           "--sync-loss", "50" if GUEST else "10"]
    if GUEST:
        # emulated ~18x slower than real time: one cycle of plant per SYNC (--clock sync),
        # and no bus log (its thread would take a third of the drives' time)
        cmd += ["--clock", "sync"]
    else:
        cmd += ["--can-log", str(artifacts / "drives-can.log")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _readline(proc, "vrc drives:", 60.0 * SLOW)
        yield proc, eds
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=30.0 * SLOW)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_canopen_master_operates_vrc_drives_on_vcan(drives_process, vcan0, artifacts):
    from vrc.controller.model import load_robot

    from tests.vcan.canopen_master import Master402, run_scenario

    proc, eds = drives_process
    files = {n: eds / f"{ROBOT}_node{n}.eds" for n in NODES}
    assert all(f.is_file() for f in files.values())
    master = Master402("socketcan", vcan0, NODES, files, period_s=0.004,
                       slow=SLOW, consumer_ms=300)
    robot = load_robot(ROBOT)
    mid = (robot.q_min + robot.q_max) / 2
    direction = {n: (1.0 if robot.home[n - 1] < mid[n - 1] else -1.0) for n in NODES}
    try:
        master.boot(20.0 * SLOW)
        master.configure()
        master.start()
        master.enable()
        result = run_scenario(master, direction, hold_s=0.8, phase_s=0.6,
                              deadline_s=60.0 * SLOW)
    finally:
        master.close()
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30.0 * SLOW)
    (artifacts / "drives-stdout.txt").write_text(out.decode() + err.decode())
    assert proc.returncode == 0, err.decode()
    assert "drives served" in out.decode()

    # gravity: 0x6077 at rest against g(q) of the robot model at the measured pose
    q = np.array([result.hold_q[n] for n in NODES])
    g = robot.gravity(q)
    kp = robot.gains.pos_kp
    lines = ["joint  g(q) N·m  0x6077 N·m  | v1 rad/s  lag1 mrad  v1/Kp mrad"
             "  | v2 rad/s  lag2 mrad  v2/Kp mrad"]
    for n in NODES:
        v1, v2 = result.speeds[0][n], result.speeds[1][n]
        lines.append(
            f"J{n}  {g[n - 1]:9.3f}  {result.hold_tau[n]:10.3f}  | {v1:8.4f}  "
            f"{1e3 * result.lags[0][n]:9.3f}  {1e3 * v1 / kp[n - 1]:10.3f}  | {v2:8.4f}  "
            f"{1e3 * result.lags[1][n]:9.3f}  {1e3 * v2 / kp[n - 1]:10.3f}")
    lines.append(f"EMCY after the heartbeat stopped: {result.emcy}")
    (artifacts / "figures.txt").write_text("\n".join(lines) + "\n")
    assert np.allclose(q, robot.home, atol=2e-3)
    for n in NODES:
        tol = 0.03 * abs(g[n - 1]) + 2.0 * result.units[n].nm_per_permille
        assert abs(result.hold_tau[n] - g[n - 1]) <= tol, (n, result.hold_tau[n], g[n - 1])
    assert abs(g[1]) > 10.0  # the shoulder carries a real load in this pose

    # position-loop lag: following error = q̇ / K_P at each constant speed
    for phase in range(2):
        for n in NODES:
            v = result.speeds[phase][n]
            lag = result.lags[phase][n]
            assert v > 0.05, (phase, n, v)
            assert lag == pytest.approx(v / kp[n - 1], rel=0.15), (phase, n, lag, v)
    for n in NODES:  # faster -> proportionally larger lag
        assert result.lags[1][n] > 1.5 * result.lags[0][n]

    # heartbeat stopped: every axis reports EMCY 0x8130 and ends in FAULT, at rest (brake)
    for n in NODES:
        assert 0x8130 in result.emcy[n], (n, result.emcy[n])
        assert result.final_states[n] == "FAULT"
        assert abs(result.final_speed[n]) < 1e-3
