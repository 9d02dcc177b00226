"""The block path of the lock-step servo stack: many whole bus cycles in one compiled call while
the steady state holds (every axis enabled in one cyclic mode, the direct PDO exchange, nothing
for supervision to act on), the same as that many :meth:`ServoSim.cycle` calls.

A position law's commands do not depend on the feedback, so a block's RPDO values are encoded at
once (vectorized, the master's arithmetic), the drives' kernel latches them SYNC by SYNC, runs
drives and plant, accounts every frame on the hub and records what the TPDOs carry; the master
decodes those afterwards. The cycles where something else happens (a fault, a deadline of the
heartbeat or SYNC supervision, a following error) are left to the cycle-by-cycle path: the
block ends before them (``controller.sim.ServoSim.run_block`` then runs that cycle and goes on).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from vrc.controller.servo.laws import (
    DecentralizedLaw,
    FeedforwardLaw,
    JointFeedback,
    JointReference,
)
from vrc.drives import kernel

#: the position laws whose commands the block path encodes ahead (they ignore the feedback)
_AHEAD = (DecentralizedLaw, FeedforwardLaw)


@dataclass(frozen=True)
class SteadyBlock:
    """What :func:`run_steady_block` ran: ``cycles`` bus cycles, and per cycle rows (cycles, n)
    of the decoded feedback ``q`` rad, ``qd`` rad/s, the commanded torque ``tau`` N·m, the
    plant's joint torque ``tau_joint`` N·m after it, the clock ``time`` (cycles,) s after it;
    ``compute_s`` the controller's own wall time (law, encoding, decoding) over the block."""

    cycles: int
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    tau_joint: np.ndarray
    time: np.ndarray
    compute_s: float


def run_steady_block(sim: object, ref_cmd: object, ref_pos: np.ndarray) -> SteadyBlock | None:
    """Run the leading cycles of a block (``ref_cmd`` a :class:`controller.sim.JointBlock`,
    ``ref_pos`` (k, n) rad) in one compiled call; None when not even the first can go that way
    (a torque law, a listener on the bus, a node not enabled, a heartbeat deadline now...)."""
    master, system, servo = sim.master, sim.system, sim.servo
    if type(servo) not in _AHEAD:
        return None
    link = master.steady_link()
    if link is None:
        return None
    k = len(ref_cmd)
    times = system.cycle_times(k)
    master_beats = master.heartbeat_plan(times[:-1])
    drive_beats, limit = system.heartbeat_plan(times, master_beats, master.config.master_node)
    beat_times = [times[1:][drive_beats[:, i]] for i in range(drive_beats.shape[1])]
    limit = min(limit, master.expiry_limit(times[:-1], beat_times))
    if limit < 1:
        return None
    c0 = time.perf_counter()
    # the commands of the cycles that may run, encoded as the master would send them
    k = limit
    taus, velocity = _commands(servo, ref_cmd, k)
    sent, good = master.steady_sent(ref_pos[:k], taus, velocity)
    if good < 1:
        return None
    k = good
    c1 = time.perf_counter()
    hub = link.hub
    node_ids = master.config.node_ids
    costs = np.array([*link.sync_cost, *link.tpdo_costs, *link.rpdo_costs,
                      hub.frame_cost(0x700 + (master.config.master_node & 0x7F), 1, False),
                      *[hub.frame_cost(0x700 + nid, 1, False) for nid in node_ids]], dtype=float)
    done, tx, stamp = system.run_steady(
        k, times[:k + 1], {key: rows[:k] for key, rows in sent.items()}, master_beats[:k],
        drive_beats[:k], costs, len(link.tpdo_costs), len(link.rpdo_costs))
    if not done:
        return None
    c2 = time.perf_counter()
    answer = system.steady_answer(tx[done - 1])
    beats = [times[1:done + 1][drive_beats[:done, i]] for i in range(drive_beats.shape[1])]
    q, qd, _ = master.steady_commit(
        link, done, times[:done], tx[:, kernel.TX_POS], tx[:, kernel.TX_VEL],
        tx[:, kernel.TX_TQ], answer, stamp, beats)
    c3 = time.perf_counter()
    return SteadyBlock(done, q, qd, taus[:done], tx[:, kernel.TX_TAU].copy(), times[1:done + 1],
                       (c1 - c0) * done / k + (c3 - c2))


def _commands(servo: object, ref_cmd: object, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The torque (offset) N·m and velocity offset rad/s rows (k, n) of a position law."""
    n = ref_cmd.q.shape[1]
    if type(servo) is DecentralizedLaw:
        return np.zeros((k, n)), np.zeros((k, n))
    taus, vel = np.empty((k, n)), np.empty((k, n))
    nothing = JointFeedback(np.zeros(n), np.zeros(n))  # (the law does not read it)
    for j in range(k):
        cmd = servo.update(JointReference(ref_cmd.q[j], ref_cmd.qd[j], ref_cmd.qdd[j]), nothing)
        taus[j], vel[j] = cmd.torque, cmd.velocity_offset
    return taus, vel
