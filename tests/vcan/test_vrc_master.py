"""vrc's own CANopen master and the emulated drives on vcan0, recorded by ``candump -L``.

The master runs threaded on python-can's ``socketcan`` (its Notifier path), the drives on their
own socketcan bus; each SYNC advances the plant by the interpolation period. can-utils'
``candump`` records the bus; read back with python-can's ``LogReader`` it must match, frame for
frame (ids, data, order), what vrc's master itself sent and received (a recording
``SocketcanBus`` subclass, below) — and, for the whole stack run by `vrc run --bus
socketcan:vcan0`, vrc's own ``--can-log`` file.
"""

from __future__ import annotations

import os
import threading
import time

import can
import numpy as np
import pytest
import vrc.controller.master as master_mod
import vrc.controller.servo as servo
from can.interfaces.socketcan import SocketcanBus

pytestmark = [pytest.mark.vcan, pytest.mark.usefixtures("vcan0")]


GUEST = os.environ.get("VRC_VCAN_GUEST") == "1"
CYCLE_S = 0.010
DEADLINE_S = 120.0 if GUEST else 20.0


class RecordingBus(SocketcanBus):
    """A socketcan bus that keeps every frame it sends and receives, in order, per direction."""

    def __init__(self, *args, marker_id: int, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.sent: list[can.Message] = []
        self.received: list[can.Message] = []
        self.marker_seen = threading.Event()
        self._marker_id = marker_id

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        super().send(msg, timeout)
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        msg, filtered = super()._recv_internal(timeout)
        if msg is not None:
            self.received.append(msg)
            if msg.arbitration_id == self._marker_id:
                self.marker_seen.set()
        return msg, filtered


def key(msg: can.Message) -> tuple[int, bytes]:
    return msg.arbitration_id, bytes(msg.data)


def test_vrc_master_motion_matches_candump(vcan0, drive_system_factory, candump, sniffer):
    system = drive_system_factory([1])
    params = list(system.params)
    candump.wait_ready(sniffer)
    bus = RecordingBus(channel=vcan0, marker_id=candump.probe_id)
    config = master_mod.MasterConfig(
        node_ids=(1,), torque_mode=False, cycle_s=CYCLE_S, heartbeat_ms=50,
        # Real time under emulation is slow and noisy: generous supervision times.
        heartbeat_consumer_s=30.0 if GUEST else 2.0, tpdo_wait_s=DEADLINE_S,
    )  # fmt: skip
    master = master_mod.CanopenMaster(bus, params, config, clock=time.time)
    try:
        system.power_on()
        master.boot()
        master.configure()
        master.enable()
        zero = np.zeros(1)

        def cycle(q: float):
            master.sync()
            fb = master.feedback()
            master.command(servo.ServoCommand(servo.SetpointKind.POSITION, np.array([q]),
                                              zero, zero))
            return fb

        for _ in range(50):
            cycle(0.0)
            if master.state is master_mod.MasterState.RUNNING:
                break
        assert master.state is master_mod.MasterState.RUNNING, master.fault_report()
        q_goal, n = 0.1, 50  # joint rad, cosine profile over 0.5 s of cycles
        for k in range(1, n + 1):
            cycle(q_goal * (1 - np.cos(np.pi * k / n)) / 2)
        for _ in range(30):
            fb = cycle(q_goal)
        assert fb.complete and not master.faults, master.fault_report()
        assert fb.q[0] == pytest.approx(q_goal, abs=2e-3)
        cycles = master.cycle
    finally:
        master.close()
    path = candump.stop(sniffer)
    # The master's Notifier is stopped; read what is left up to the end marker ourselves.
    end = time.monotonic() + DEADLINE_S
    while not bus.marker_seen.is_set() and time.monotonic() < end:
        bus.recv(timeout=1.0)
    bus.shutdown()
    assert bus.marker_seen.is_set()

    logged = [m for m in can.LogReader(str(path)) if m.arbitration_id != candump.probe_id]
    sent = [key(m) for m in bus.sent]
    received = [key(m) for m in bus.received if m.arbitration_id != candump.probe_id]
    master_ids = {cob for cob, _ in sent}  # SYNC, NMT, SDO requests, RPDOs
    assert master_ids.isdisjoint(cob for cob, _ in received)
    # Split candump's record by direction: the master's frames in the order it sent them, the
    # drives' frames in the order the master received them; together, the whole record.
    assert len(logged) == len(sent) + len(received)
    assert [key(m) for m in logged if m.arbitration_id in master_ids] == sent
    assert [key(m) for m in logged if m.arbitration_id not in master_ids] == received
    # Protocol content: one SYNC per cycle, each answered by node 1's TPDO1.
    ids = [m.arbitration_id for m in logged]
    assert ids.count(0x080) == cycles
    assert ids.count(0x181) == cycles


SHORT_PROGRAM = """PROGRAM short
BEGIN
  MOVE JOINT TO {5, 45, -135, 0, -90, 0}
  WRITE LUN_CRT ('moved', NL)
END short
"""


def test_vrc_run_can_log_matches_candump(vcan0, candump, sniffer, tmp_path):
    """The whole stack (`vrc run`, interpreter to drives) on socketcan vcan0 in real time:
    vrc's own ``--can-log`` and can-utils' ``candump -L`` hold the same frames in the same
    order (ids and data)."""
    import subprocess
    import sys

    candump.wait_ready(sniffer)
    program = tmp_path / "short.pdl"
    program.write_text(SHORT_PROGRAM)
    own_log = tmp_path / "vrc.log"
    proc = subprocess.run(
        [sys.executable, "-m", "vrc.controller.cli", "run", str(program), "--bus",
         f"socketcan:{vcan0}", "--can-log", str(own_log), "--json"],
        capture_output=True, text=True, timeout=DEADLINE_S * 3, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "moved" in proc.stderr
    path = candump.stop(sniffer)
    # Compared in the order of the kernel's time stamps (one per frame, the same in every
    # socket that receives it): on a 2-CPU guest, vcan hands frames sent from two CPUs to the
    # sockets through per-CPU queues, so a reader may see a request after its own answer
    # (seen: candump printed an SDO response 2 µs before the request it answers).
    dumped = [key(m) for m in sorted(can.LogReader(str(path)), key=lambda m: m.timestamp)
              if m.arbitration_id != candump.probe_id]
    ours = [key(m) for m in sorted(can.LogReader(str(own_log)), key=lambda m: m.timestamp)]
    assert len(ours) > 100
    assert ours == dumped
    ids = [cob for cob, _ in ours]
    assert ids.count(0x080) > 10  # SYNCs
    assert 0x701 in ids and 0x706 in ids  # boot-up / heartbeats of all six drives
