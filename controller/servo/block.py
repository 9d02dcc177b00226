"""The block path of the lock-step servo stack: many whole bus cycles in one compiled call while
the steady state holds (every axis enabled in one cyclic mode, the direct PDO exchange, nothing
for supervision to act on), the same as that many :meth:`ServoSim.cycle` calls.

A position law's commands do not depend on the feedback, so a block's RPDO values are encoded at
once (vectorized, the master's arithmetic), the drives' kernel latches them SYNC by SYNC, runs
drives and plant, accounts every frame on the hub and records what the TPDOs carry; the master
decodes those afterwards. A torque law (PD + gravity, computed torque) needs each cycle's
feedback: ``block_kernel.torque_cycles`` runs the drives' cycle parts and the compiled law
(:mod:`vrc.controller.servo.law_kernels`) in one loop, decoding and encoding as the master does
(it lives here: it calls both packages' code). It is compiled the first time a torque law runs
in blocks, so a run of a position law never compiles it.

The cycles where something else happens (a fault, a deadline of the heartbeat or SYNC
supervision, a following error) are left to the cycle-by-cycle path: the block ends before them
(``controller.sim.ServoSim.run_block`` then runs that cycle and goes on).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from vrc.controller.servo.laws import (
    ComputedTorqueLaw,
    DecentralizedLaw,
    FeedforwardLaw,
    JointFeedback,
    JointReference,
    PdGravityLaw,
)
from vrc.drives import kernel

#: the position laws whose commands the block path encodes ahead (they ignore the feedback)
_AHEAD = (DecentralizedLaw, FeedforwardLaw)
#: the torque laws whose compiled form runs inside the block loop (:func:`torque_cycles`)
_INSIDE = (PdGravityLaw, ComputedTorqueLaw)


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
    inside = type(servo) in _INSIDE and getattr(servo, "_kernel", None) is not None
    if type(servo) not in _AHEAD and not inside:
        return None
    link = master.steady_link()
    if link is None:
        return None
    k = len(ref_cmd)
    plan = system.plan_block(k, *master.heartbeat_inputs())
    if plan is None or plan.limit < 1:
        return None
    c0 = time.perf_counter()
    k, times = plan.limit, plan.times
    fused = None
    if inside:  # the law runs in the loop: its torques and their RPDO values come out of it
        taus = np.zeros((k, ref_cmd.q.shape[1]))
        sent, _ = master.steady_sent(ref_pos[:k])  # (the torques: zeros until the loop)
        key = master.steady_key("torque")
        sent[key] = np.zeros(sent[key].shape)
        fused = _fused(sim, ref_cmd, k, taus, sent[key])
    else:  # the commands of the cycles that may run, encoded as the master would send them
        taus, velocity = _commands(servo, ref_cmd, k)
        zero = type(servo) is DecentralizedLaw  # (no offsets: zeros, as the master encodes them)
        sent, good = master.steady_sent(ref_pos[:k], None if zero else taus,
                                        None if zero else velocity)
        if good < 1:
            return None
        k = good
    c1 = time.perf_counter()
    done, tx, stamp, tripped = system.run_steady(
        k, times[:k + 1], {key: rows[:k] for key, rows in sent.items()}, plan,
        master.block_costs(link), len(link.tpdo_costs), len(link.rpdo_costs), fused)
    if not done:
        return None
    c2 = time.perf_counter()
    answer = system.steady_answer(tx[done - 1])
    q, qd, _ = master.steady_commit(
        link, done, times[:done], tx[:, kernel.TX_POS], tx[:, kernel.TX_VEL],
        tx[:, kernel.TX_TQ], answer, stamp, _last_beats(master, plan, done - tripped),
        float(plan.master_next[done - 1]))
    if tripped:  # the last cycle's supervision, in Python (a fault, EMCY, heartbeats...)
        system.supervise_after()
    c3 = time.perf_counter()
    # the controller's time: its share of the setup, the decoding; a torque law runs inside
    # the loop, so there the whole loop counts (drives and plant included: an upper bound)
    spent = (c1 - c0) * done / k + (c3 - c2) + ((c2 - c1) if fused is not None else 0.0)
    return SteadyBlock(done, q, qd, taus[:done], tx[:, kernel.TX_TAU].copy(), times[1:done + 1],
                       spent)


def _last_beats(master: object, plan: object, ran: int) -> list:
    """(node, s) of the last heartbeat each drive sent in the first ``ran`` cycles of
    ``plan``, for the nodes that sent one."""
    if not ran:
        return []
    seen = plan.drive_seen[ran - 1].tolist()
    return [(node, t) for node, t in zip(master.config.node_ids, seen, strict=True) if t == t]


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


def _fused(sim: object, ref_cmd: object, k: int, taus: np.ndarray, sent: np.ndarray) -> tuple:
    """The kernel and the extra arguments of a torque law's block (``DriveSystem.run_steady``'s
    ``fused``): the law's compiled arrays, its references, the master's scaling; ``taus`` and
    ``sent`` (k, n) receive the law's torques N·m and their RPDO values ‰."""
    # Imported here: a run of a position law neither loads nor compiles the fused loop.
    from vrc.controller.servo.block_kernel import torque_cycles

    master, servo = sim.master, sim.servo
    _fn, cfg, body, coef, ws, sc = servo._kernel
    sc_ = master.scaling
    lead = float(sim.command_lead)
    rows = [np.ascontiguousarray(a[:k]) for a in (ref_cmd.q, ref_cmd.qd, ref_cmd.qdd)]
    return torque_cycles, (cfg, body, coef, lead, *rows, ws, sc,
                            np.ascontiguousarray(sc_.counts_per_rad, dtype=float),
                            np.ascontiguousarray(master._permille_per_nm, dtype=float),
                            taus, sent)
