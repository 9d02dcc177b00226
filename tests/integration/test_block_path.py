"""The block path (ServoSim.run_block running stretches of steady cycles in one compiled call,
controller.servo.block) against the same calls cycle by cycle (ServoSim.run_block_reference).

Two simulations get the same sequence of blocks and the same fault injections between them; after
every block both must hold the same state everywhere the cycle-by-cycle path leaves one: plant,
drive loops and set-points, the nodes' objects and pending RPDOs, heartbeat timers and consumers,
the hub's frame counts, time stamps and bus-load statistics, the master's decoded image,
heartbeat records, faults and state — and the blocks must report the same feedback, commands and
times. The faults (following error, drive fault, lost heartbeats of a drive and of the master,
lost TPDO, killed node, targets beyond the software limits) start between blocks and act inside
the next one, which must stop before the cycle in which the Python path acts.
"""

from __future__ import annotations

import numpy as np
import pytest
from vrc.controller import sim as sim_module
from vrc.controller.model import load_robot
from vrc.controller.servo import JOINT_LAWS, ControlLaw
from vrc.controller.servo.block import run_steady_block
from vrc.controller.sim import JointBlock, ServoSim, _sample_many
from vrc.drives.cia402 import EmcyCode

from tests.integration.servo_cases import short_cycloid


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def reference(puma):
    return short_cycloid(puma)


def _started(puma, reference, law, fast, **kw):
    sim = ServoSim(puma, law, block_path=fast, **kw)
    sim.start(reference.sample(0.0).q)
    return sim


def _references(sim, reference, cycles, offset=None, start=0):
    """The block references of ``cycles`` cycles from cycle ``start`` of the motion (``offset``
    (n,) rad added to the CSP targets)."""
    dt = sim.profile.cycle_s
    ts = (start + np.arange(cycles)) * dt
    cq, cqd, cqdd = _sample_many(reference, ts + sim.command_lead)
    pq = _sample_many(reference, ts + sim.position_lead)[0]
    if offset is not None:
        pq = pq + offset
    return JointBlock(cq, cqd, cqdd), pq


def _state(sim):
    """Everything the cycle-by-cycle path leaves behind that a later cycle or a reader sees."""
    system, master, hub = sim.system, sim.master, sim.system.bus.hub
    lp = system.loops
    nodes = system.nodes
    return {
        "time": system.time, "steps": system._steps, "q": system.q, "qd": system.qd,
        "qdd": system.qdd, "tau_joint": np.array(system.tau_joint), "st": lp.st.copy(),
        "sp": lp.sp.copy(), "p_target": list(lp.p_target), "code": list(lp.code),
        "values": [{k: v for k, v in node.values.items() if k[0] >= 0x6000 or k[0] < 0x2000}
                   for node in nodes],
        "pending": [p.pending for node in nodes for p in node.rpdos],
        "clamped": [node.pos_clamped for node in nodes],
        "states": [node.state for node in nodes], "memo": [node._cw_memo for node in nodes],
        "hb_next": [node.hb_next for node in nodes],
        "consumers": [[list(e) for e in node.consumers] for node in nodes],
        "sync_watch": dict(system.sync_watch._last),
        "hub": (hub.time, hub.frames_total, hub.max_load, hub.cycle_stats, hub._cursor,
                hub._cycle_start, hub._cycle_frames, hub._cycle_bits, hub._cycle_busy),
        "master": (master.cycle, master.state, master._hb_next, master._last_stamp,
                   dict(master.heartbeats._last), dict(master.heartbeats.states),
                   master.heartbeats._oldest, master._received, master._fed_direct,
                   master._sw_seen, master._states_seen, list(master._cw)),
        "img": dict(master._img), "prev_q": master._prev_q, "last_q": master._last_q,
        "direct_rows": None if master._direct_rows is None else master._direct_rows[1],
        "faults": [(f.kind, f.node, f.time, f.code, f.detail) for f in master.faults],
        "emcy": [(f.node, f.code) for f in master.emcy_log],
    }


def _assert_same_state(a, b):
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if key in ("q", "qd"):  # the plant's state: to 1e-9 rad (in fact bit for bit)
            assert np.abs(x - y).max() <= 1e-9, key
            continue
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert (x is None) == (y is None) and np.array_equal(x, y), key
            continue
        assert x == y, key


def _assert_same_block(a, b):
    assert a.cycles == b.cycles
    assert np.abs(a.q - b.q).max(initial=0.0) <= 1e-9
    assert np.abs(a.qd - b.qd).max(initial=0.0) <= 1e-9
    assert np.array_equal(a.tau, b.tau)
    assert np.array_equal(a.tau_joint, b.tau_joint)
    assert np.array_equal(a.time, b.time)


def _twin(puma, reference, law, steps, **kw):
    """Run ``steps`` — (cycles, action(sim) or None, offset) — on a block-path sim and a
    reference sim; compare after every block; returns the two sims' blocks and the fast sim."""
    fast = _started(puma, reference, law, True, **kw)
    slow = _started(puma, reference, law, False, **kw)
    _assert_same_state(_state(fast), _state(slow))
    blocks = []
    start = 0
    try:
        for cycles, action, offset in steps:
            if action is not None:
                action(fast)
                action(slow)
            ref_f = _references(fast, reference, cycles, offset, start)
            ref_s = _references(slow, reference, cycles, offset, start)
            bf = fast.run_block(*ref_f)
            bs = slow.run_block(*ref_s)
            _assert_same_block(bf, bs)
            _assert_same_state(_state(fast), _state(slow))
            blocks.append(bf)
            start += bf.cycles
        return blocks, fast
    finally:
        fast.close()
        slow.close()


@pytest.mark.parametrize("law", JOINT_LAWS)
def test_every_law_runs_the_same_in_blocks(puma, reference, law, monkeypatch):
    """Nominal motion in blocks of 7, 30 and 45 cycles (each crossing heartbeats of the drives
    and of the master), then cycle by cycle: the same as cycle by cycle throughout, and every
    cycle of the blocks ran in compiled calls (the torque laws' in the fused loop with the
    compiled law)."""
    compiled = []

    def counting(*args):
        part = run_steady_block(*args)
        compiled.append(0 if part is None else part.cycles)
        return part

    monkeypatch.setattr(sim_module, "run_steady_block", counting)
    steps = [(7, None, None), (30, None, None), (45, None, None)] + [(1, None, None)] * 5
    blocks, _ = _twin(puma, reference, law, steps)
    assert [b.cycles for b in blocks] == [s[0] for s in steps]
    assert sum(compiled) == sum(s[0] for s in steps)


def test_a_steady_block_is_one_compiled_call_across_heartbeats(puma, reference):
    """The whole block runs in one call of the kernel, heartbeats of all drives and of the
    master inside it (13 PDO frames per cycle plus those heartbeats on the hub)."""
    sim = _started(puma, reference, ControlLaw.DECENTRALIZED, True)
    try:
        hub = sim.system.bus.hub
        before = hub.frames_total
        part = run_steady_block(sim, *_references(sim, reference, 50))
        assert part is not None and part.cycles == 50
        beats = hub.frames_total - before - 13 * 50
        # 200 ms: every drive beats each 20 ms (10 each), the master too
        assert 6 * 9 + 9 <= beats <= 7 * 11
    finally:
        sim.close()


def _external(sim):
    sim.system.set_external_torque(np.array([0, 400.0, 0, 0, 0, 0]))


def _drive_fault(sim):
    sim.system.inject_fault(2, EmcyCode.MOTOR_TEMPERATURE)


def _drive_heartbeat(sim):
    sim.system.stop_heartbeat(5)


def _master_heartbeat(sim):
    sim.master.heartbeat_period = 0.0  # the drives' consumers time out after 50 ms


def _lost_tpdo(sim):
    sim.system.drop_tpdo(3, 1, 1)


def _kill(sim):
    sim.system.kill_node(4)


_FAULTS = {"following-error": _external, "drive-fault": _drive_fault,
           "drive-heartbeat-lost": _drive_heartbeat, "master-heartbeat-lost": _master_heartbeat,
           "lost-tpdo": _lost_tpdo, "killed-node": _kill}


_FAULT_CASES = [(law, fault) for fault in _FAULTS
                for law in (ControlLaw.DECENTRALIZED, ControlLaw.FEEDFORWARD,
                            ControlLaw.COMPUTED_TORQUE)
                if not (law is ControlLaw.COMPUTED_TORQUE and fault == "following-error")]


@pytest.mark.parametrize(("law", "fault"), _FAULT_CASES,
                         ids=[f"{law.value}-{fault}" for law, fault in _FAULT_CASES])
def test_faults_inside_a_block_stop_it_where_the_cycles_would(puma, reference, law, fault):
    """A fault started before a block acts inside it: the block stops after the cycle in which
    the master records it (the cycle the Python path ran), with everything the same; the stop
    then runs in further blocks (cycle by cycle, as the master is no longer RUNNING)."""
    kw = {"master_overrides": {"following_error_window": 0.1}}
    steps = [(20, None, None), (60, _FAULTS[fault], None)] + [(40, None, None)] * 3
    blocks, sim = _twin(puma, reference, law, steps, **kw)
    assert sim.master.faults  # detected
    assert blocks[1].cycles < 60  # and the block stopped at it
    if fault in ("drive-heartbeat-lost", "master-heartbeat-lost", "following-error"):
        assert blocks[1].cycles > 3  # (these act a while later: the block ran up to them)


def _narrow(sim):
    """Joint 1's software limits 0x607D narrowed to ±0.02 rad around where it is."""
    node = sim.system.nodes[0]
    enc = int(sim.system.loops.enc[0])
    margin = round(0.02 * sim.system.loops.kc[0])
    node.write(0x607D, 1, enc - margin)
    node.write(0x607D, 2, enc + margin)


def test_a_software_limit_in_torque_mode_stops_the_block_where_the_cycles_would(puma, reference):
    """CST: the drive faults (EMCY reference limit) when joint 1 leaves its software limits; the
    fused loop stops before that cycle and the Python path runs it."""
    steps = [(10, None, None), (80, _narrow, None), (40, None, None)]
    blocks, sim = _twin(puma, reference, ControlLaw.COMPUTED_TORQUE, steps)
    assert [f.node for f in sim.master.faults][:1] == [1]
    assert 3 < blocks[1].cycles < 80


def test_targets_beyond_the_software_limits_are_clamped_alike(puma, reference):
    """CSP targets past 0x607D: the drives clamp them (and set the internal-limit bit) in the
    block as on the Python path (joint 1's limits narrowed: the motion runs into one)."""
    seen = []

    def look(sim):
        seen.append(sim.system.nodes[0].pos_clamped)

    steps = [(10, None, None), (30, _narrow, None), (20, look, None)]
    _twin(puma, reference, ControlLaw.DECENTRALIZED, steps)
    assert seen == [True, True]  # (both sims: clamped when the block ended)


def test_the_run_loop_in_blocks_gives_the_cycle_by_cycle_trace(puma, reference):
    """ServoSim.run in blocks (no hook) against run with a do-nothing hook (the loop cycle by
    cycle, as before the block path): the same trace, faults, final state and bus statistics,
    nominal and with a drive's heartbeat lost, on a position and a torque law."""
    def run(hook, fault, law):
        sim = ServoSim(puma, law, master_overrides={"following_error_window": 0.01})
        sim.start(reference.sample(0.0).q)
        fault(sim)
        try:
            out = sim.run(reference, extra_s=0.1, on_cycle=hook, stop_after_fault_s=0.1)
            hub = sim.system.bus.hub
            return out, (hub.frames_total, hub.max_load, hub.cycle_stats), _state(sim)
        finally:
            sim.close()

    cases = [(lambda s: None, ControlLaw.DECENTRALIZED), (_drive_heartbeat,
             ControlLaw.DECENTRALIZED), (_drive_heartbeat, ControlLaw.COMPUTED_TORQUE)]
    for fault, law in cases:
        (a, hub_a, st_a), (b, hub_b, st_b) = run(None, fault, law), \
            run(lambda *x: None, fault, law)
        assert len(a.t) == len(b.t)
        assert np.abs(a.q - b.q).max() <= 1e-9 and np.array_equal(a.tau, b.tau)
        assert [(f.kind, f.node, f.time) for f in a.faults] == \
            [(f.kind, f.node, f.time) for f in b.faults]
        assert a.final_state is b.final_state and hub_a == hub_b
        _assert_same_state(st_a, st_b)
        assert len(a.compute_s) == len(a.t)
