"""The block path keeps what it derives from the configuration (the kernel's constant rows, RPDO
layout, heartbeat periods and consumers, SYNC time-outs, frame costs) between blocks
(``DriveSystem._steady_statics``). A configuration change between two blocks must be seen by
the next one: each case changes something between blocks on a block-path sim and on a
cycle-by-cycle reference sim (``ServoSim.run_block_reference``) and both must go on alike, state
for state (the comparison of tests/integration/test_block_path.py), the block path still running
its cycles in compiled calls where the steady state holds.
"""

from __future__ import annotations

import numpy as np
import pytest
from vrc.controller import sim as sim_module
from vrc.controller.model import load_robot
from vrc.controller.servo import ControlLaw
from vrc.controller.servo.block import run_steady_block
from vrc.controller.servo.laws import JointReference
from vrc.drives import kernel

from tests.integration.servo_cases import short_cycloid
from tests.integration.test_block_path import _references, _started, _twin


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def reference(puma):
    return short_cycloid(puma)


def _write_all(index, sub, value_of):
    """An SDO-style write (DriveNode.write: validation and side effects) on every node."""
    def action(sim):
        for node in sim.system.nodes:
            node.write(index, sub, value_of(sim, node))
    return action


def _limits_here(sim, node):
    return int(sim.system.loops.enc[node.i]) - round(0.03 * sim.system.loops.kc[node.i])


def _cycle_by_cycle(cycles):
    """A few cycles through ServoSim.cycle between blocks (what the control unit does at events),
    holding the present position."""
    def action(sim):
        for _ in range(cycles):
            q = sim.system.q
            hold = JointReference(q, np.zeros_like(q), np.zeros_like(q))
            sim.cycle(hold, hold)
    return action


def _sync_factor(factor):
    def action(sim):
        sim.system.sync_watch.factor = factor
    return action


# (name, action, law, the cycles after it must still run in compiled calls)
_CASES = {
    # the kernel's constant rows: software limits (low limit just below: the targets clamp)
    "software-limit": (_write_all(0x607D, 1, _limits_here), ControlLaw.DECENTRALIZED, True),
    # target window (the statusword's target-reached bit) and position offset 0x60B0
    "target-window": (_write_all(0x6067, 0, lambda s, n: 1), ControlLaw.DECENTRALIZED, True),
    "position-offset": (_write_all(0x60B0, 0, lambda s, n: 40), ControlLaw.FEEDFORWARD, True),
    # the rated torque (‰ scaling of the torque actual value and of the set-points)
    "rated-torque": (_write_all(0x6076, 0, lambda s, n: int(n.values[(0x6076, 0)] * 1.25)),
                     ControlLaw.COMPUTED_TORQUE, True),
    # heartbeat producer period and the drives' consumer time-out of the master (shorter than
    # the master's period: the drives must find it lost inside the next block)
    "producer-period": (_write_all(0x1017, 0, lambda s, n: 12), ControlLaw.DECENTRALIZED, True),
    "consumer-timeout": (_write_all(0x1016, 1, lambda s, n: 0x7F << 16 | 15),
                         ControlLaw.DECENTRALIZED, False),
    # the SYNC time-out: a factor under one cycle makes every node fault at once
    "sync-factor": (_sync_factor(0.9), ControlLaw.DECENTRALIZED, False),
    # cycles run one by one between blocks (the cached rows stay right after them)
    "python-cycles": (_cycle_by_cycle(3), ControlLaw.COMPUTED_TORQUE, True),
}


@pytest.mark.parametrize("case", list(_CASES))
def test_a_configuration_change_between_blocks_is_seen_by_the_next(puma, reference, case,
                                                                    monkeypatch):
    action, law, steady_after = _CASES[case]
    compiled = []

    def counting(*args):
        part = run_steady_block(*args)
        compiled.append(0 if part is None else part.cycles)
        return part

    monkeypatch.setattr(sim_module, "run_steady_block", counting)
    steps = [(20, None, None), (40, action, None), (30, None, None)]
    blocks, sim = _twin(puma, reference, law, steps)
    assert compiled[0] == 20  # (the first block ran compiled and filled the cache)
    if steady_after:
        assert sum(compiled) >= sum(b.cycles for b in blocks) - 4
    else:  # the change acted inside the next block: a fault, the block stopped at it
        assert sim.master.faults and blocks[1].cycles < 40


def test_the_cache_is_kept_while_nothing_changes_and_renewed_on_a_write(puma, reference):
    """The configuration is derived once for consecutive blocks, again after a node's object
    is written (and the block then reads the new value: the clamped targets)."""
    sim = _started(puma, reference, ControlLaw.DECENTRALIZED, True)
    try:
        sim.run_block(*_references(sim, reference, 10))
        statics = sim.system._steady
        sim.run_block(*_references(sim, reference, 10, start=10))
        assert sim.system._steady is statics
        node = sim.system.nodes[0]
        node.write(0x607D, 2, int(sim.system.loops.enc[0]) + 5)  # just above joint 1
        sim.run_block(*_references(sim, reference, 10, start=20))
        assert sim.system._steady is not statics
        assert sim.system._steady.ax[kernel.AX_HI, 0] == node.values[(0x607D, 2)]
    finally:
        sim.close()
