"""vrc's own master produces a heartbeat (0x700 + 0x7F) and makes every drive consume it
(0x1016:1), so the drives stop on their own when the master dies (lock-step, virtual clock)."""

from __future__ import annotations

import can
import numpy as np
import pytest
from vrc.controller.model import load_robot
from vrc.controller.servo import ControlLaw, JointReference
from vrc.controller.sim import ServoSim
from vrc.drives.cia402 import State402


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


def test_master_heartbeat_is_produced_and_consumed_by_the_drives(puma):
    frames: list[tuple[float, int, bytes]] = []
    sim = ServoSim(puma, ControlLaw.DECENTRALIZED,
                   listeners=[lambda m: frames.append((m.timestamp, m.arbitration_id,
                                                       bytes(m.data)))])
    q = (puma.q_min + puma.q_max) / 2
    sim.start(q)
    try:
        hold = JointReference(q, np.zeros(6), np.zeros(6))
        for _ in range(100):  # 0.4 s
            sim.cycle(hold, hold)
        beats = [(t, d) for t, cob, d in frames if cob == 0x77F]
        assert beats and all(d == b"\x05" for _, d in beats)  # OPERATIONAL
        steady = np.diff([t for t, _ in beats])[1:]
        assert np.allclose(steady, 0.020, atol=1e-3)  # the nodes' 20 ms, on the virtual clock
        cfg = sim.master.config
        for node in sim.system.nodes:
            assert node.values[(0x1016, 1)] == 0x7F << 16 | round(cfg.heartbeat_consumer_s * 1e3)

        # the master dies; someone else keeps the SYNC going, so only the heartbeat is missing
        system, bus = sim.system, sim.master.bus
        t_dead = system.time
        for _ in range(40):  # 0.16 s > the 50 ms consumer time
            bus.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
            system.advance(sim.profile.cycle_s)
        emcy = [(t, cob, d) for t, cob, d in frames if 0x81 <= cob <= 0x86 and t > t_dead]
        assert sorted(cob for _, cob, _ in emcy) == list(range(0x81, 0x87))
        assert all(d[:2] == bytes.fromhex("3081") for _, _, d in emcy)  # EMCY 0x8130
        assert all(t - t_dead <= cfg.heartbeat_consumer_s + 0.021 for t, _, _ in emcy)
        snap = system.snapshot()
        assert all(s is State402.FAULT for s in snap.states)
        assert all(snap.brakes)  # stopped and held
        assert all(n.fault_reason == "heartbeat of node 127 lost" for n in system.nodes)
    finally:
        sim.close()


def test_no_master_heartbeat_when_switched_off(puma):
    frames: list[int] = []
    sim = ServoSim(puma, ControlLaw.DECENTRALIZED, master_overrides={"master_heartbeat_ms": 0},
                   listeners=[lambda m: frames.append(m.arbitration_id)])
    q = (puma.q_min + puma.q_max) / 2
    sim.start(q)
    try:
        hold = JointReference(q, np.zeros(6), np.zeros(6))
        for _ in range(20):
            sim.cycle(hold, hold)
        assert 0x77F not in frames
        assert all(node.values[(0x1016, 1)] == 0 for node in sim.system.nodes)
    finally:
        sim.close()
