"""The motion queue: planned segments, fly-by look-ahead, path-time scaling and settling.

The control unit submits planned segments (one per MOVE) with their fly setting and
termination rule. Consecutive MOVEFLY segments form a *chain* that the planner joins into one
blended :class:`planner.blend.Trajectory`; a segment submitted while the chain's last segment is
still flying is joined in as long as the already-executed part of the trajectory stays exactly
the same (checked by sampling), otherwise it waits for the chain to end.

Every bus cycle :meth:`MotionQueue.reference` advances the path clock (HOLD, START and the
override act there, see :mod:`controller.timescale`) and returns the joint reference: the
set-points ahead (the servo's leads) interpolated between the trajectory's 100 Hz knots in path
time (DESIGN.md "Time", :mod:`controller.servo.knots`; the knots are sampled in blocks, with the
motions' joins and the chain's end as knots too), the reference *now* — on which the errors are
measured — sampled exactly from the plan. A chain's
last motion terminates when the path time has reached its end *and* the measured position
satisfies its :class:`Termination` (or its settling time-out expires).

The references of the next few cycles are computed at once (:class:`_Block`): a copy of the
path clock predicts its next steps, the plan and the knots are sampled for all of them in one
vectorized call, and each cycle takes its row while the real clock's step is the predicted one
(HOLD, an override change or a joined motion end the block; the next cycle starts a new one).
The figures are the same floats as cycle by cycle: element-wise sampling does not depend on
how many times are sampled together, and the knot blocks are chosen by the same rule.
"""

from __future__ import annotations

import bisect
import copy
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from vrc.controller.servo.knots import KNOT_PERIOD_S, Knots
from vrc.controller.timescale import PathClock, PathTime

__all__ = ["Entry", "EntryState", "MotionQueue", "QueueBlock", "Reference", "TermType",
           "Termination"]


class TermType(Enum):
    """$TERM_TYPE: how a motion's end is judged (on measured positions)."""

    FINE = "FINE"
    COARSE = "COARSE"
    NOSETTLE = "NOSETTLE"
    JNT_FINE = "JNT_FINE"
    JNT_COARSE = "JNT_COARSE"


#: joint-space tolerances of JNT_FINE / JNT_COARSE (rad): 0.01° and 0.1°
JOINT_TOLERANCE = {TermType.JNT_FINE: math.radians(0.01), TermType.JNT_COARSE: math.radians(0.1)}


@dataclass(frozen=True)
class Termination:
    """When a stopping motion counts as terminated: ``tolerance`` m for FINE/COARSE (TCP
    distance to the target), joint tolerances for JNT_*, and the settling time-out (s)."""

    type: TermType = TermType.FINE
    tolerance: float = 0.001
    timeout: float = 2.0


#: rad: a queued motion starting this close to where the arm holds needs no re-plan
RESTART_TOL_RAD = 1e-9


class EntryState(Enum):
    PENDING = "pending"
    RUNNING = "running"
    SETTLING = "settling"
    DONE = "done"
    CANCELLED = "cancelled"


@dataclass(eq=False)
class Entry:
    """One submitted motion: its planned segment, fly setting (None = stop) and end rule."""

    id: int
    segment: object
    fly: object | None
    term: Termination
    target_q: np.ndarray
    target_pose: np.ndarray
    start_pose: np.ndarray
    state: EntryState = EntryState.PENDING
    t_start: float = 0.0  # within its chain's trajectory (s of path time)
    t_end: float = 0.0
    settle_started: float = -1.0
    settle_timed_out: bool = False
    arrival_error: float = math.nan  # m (TCP) or rad (JNT_*), measured when it terminated
    started_at: float = math.nan  # virtual time when it started / ended
    ended_at: float = math.nan
    payload: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Reference:
    """Joint reference at a bus cycle: q (n,) rad, qd (n,) rad/s, qdd (n,) rad/s²."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


class _Chain:
    def __init__(self, entries: list[Entry], trajectory):
        self.entries = entries
        self.trajectory = trajectory
        self.knots: Knots | None = None  # the block of knots in use (path time)
        self.knots_of: object = None  # the trajectory they were sampled from
        self.block: _Block | None = None  # the references of the coming cycles
        self.knot_grid: _KnotGrid | None = None  # the block of knot times the knots are of
        self.block_size = BLOCK_MIN  # cycles the next block predicts (doubles while used up)


#: cycles a reference block predicts: from BLOCK_MIN after a block ended early (HOLD, override,
#: a skip of quiet cycles: a perfect servo's run ends almost every block early) doubling up to
#: BLOCK_MAX while blocks are used up
BLOCK_MIN, BLOCK_MAX = 1, 64


class _KnotGrid:
    """The knot times of one block (what :meth:`Knots.of` samples for ``t_end``, ``period``,
    ``t_start`` and ``breaks``), of which :meth:`window` samples the part in use."""

    #: knots a first window spans beyond the path time (it doubles while the path time runs on)
    WINDOW_MIN = 8

    def __init__(self, trajectory, t_end: float, period: float, t_start: float,
                 breaks: np.ndarray):
        self.trajectory = trajectory
        # the grid of Knots.of, step by step
        m = max(2, int(np.ceil((t_end - t_start) / period - 1e-9)) + 1)
        t = t_start + np.arange(m) * period
        b = np.asarray(breaks, dtype=float)
        b = b[(b > t[0]) & (b < t[-1])]
        if len(b):  # (without: the grid is already sorted and apart: np.unique keeps it)
            t = np.unique(np.concatenate([t, b]))
            keep = np.concatenate([[True], np.diff(t) > 1e-9])
            t = t[keep]
        self.t = t
        self._tlist = t.tolist()
        self._span = self.WINDOW_MIN

    def whole(self) -> Knots:
        """Knots at every time of this grid (sampled once): a window as wide as the grid, whose
        polynomials are those of any window of it."""
        whole = getattr(self, "_whole", None)
        if whole is None:
            smp = self.trajectory.sample_many(self.t)
            whole = self._whole = Knots(self.t, np.asarray(smp.q, float),
                                        np.asarray(smp.qd, float), np.asarray(smp.qdd, float))
        return whole

    def window(self, lo: float, hi: float, previous: Knots | None) -> Knots:
        """Knots of this grid from the last knot at or before ``lo`` to past the first one
        after ``hi`` (s): ``WINDOW_MIN`` knots further, twice as many as last time when the path
        time has run on out of ``previous`` (a window of this grid) without a jump."""
        tl = self._tlist
        last = len(tl) - 1
        i0 = max(bisect.bisect_right(tl, lo) - 1, 0)
        i1 = min(bisect.bisect_right(tl, hi), last)  # the first knot after hi (or the end)
        running_on = previous is not None and previous.t[0] <= lo <= previous.t[-1]
        self._span = min(2 * self._span, len(tl)) if running_on else self.WINDOW_MIN
        i1 = min(max(i1, i0 + 1) + self._span, last)
        t = self.t[i0:i1 + 1]
        smp = self.trajectory.sample_many(t)
        return Knots(t, np.asarray(smp.q, float), np.asarray(smp.qd, float),
                     np.asarray(smp.qdd, float))


class _Block:
    """The un-scaled references of the coming cycles of one chain, predicted at once.

    ``steps`` [k] is the path clock's step of cycle k; ``q``/``qd``/``qdd`` (k, 1 + leads, n)
    the plan at it (index 0: exactly at τ; then at each lead); ``pose`` (k, 4, 4) the plan's
    Cartesian pose at τ (None for joint-space plans); ``knots`` [k] the knot block in use after
    cycle k (the chain's, as cycle-by-cycle sampling would have left it)."""

    __slots__ = ("dt", "knots", "leads", "next", "pose", "q", "qd", "qdd", "steps",
                 "trajectory")

    def __init__(self, trajectory, dt: float, leads: tuple, steps: list, q, qd, qdd, pose,
                 knots: list):
        self.trajectory, self.dt, self.leads = trajectory, dt, leads
        self.steps, self.q, self.qd, self.qdd, self.pose = steps, q, qd, qdd, pose
        self.knots = knots
        self.next = 0


@dataclass(frozen=True, eq=False)
class QueueBlock:
    """The references of ``count`` coming cycles of ``dt`` s (:meth:`MotionQueue.plan_block`):
    ``q``/``qd``/``qdd`` (count, 1 + len(leads), n) rad, rad/s, rad/s² — index 0 the reference
    now (exactly the plan), then the set-point at each lead — path-time scaled, row ``j`` the
    floats :meth:`MotionQueue.reference` gives at the ``j``-th cycle; ``pose`` (count, 4, 4) the
    plan's Cartesian pose now (None for joint-space plans). While the queue is idle (``chain``
    None) the arrays are None: every cycle's reference is the hold position ``hold_q`` at rest,
    now and at each lead."""

    count: int
    dt: float
    leads: tuple
    chain: object
    block: object
    q: np.ndarray | None
    qd: np.ndarray | None
    qdd: np.ndarray | None
    pose: np.ndarray | None


#: knots sampled per block (one vectorized ``sample_many`` per 0.64 s of path time)
KNOT_BLOCK = 64


class MotionQueue:
    """Queued motions on one arm.

    Args:
        robot: the controller's robot model (``fk``), for settling checks.
        join: ``join(segments, flys) -> trajectory`` (the planner's blender, robot bound).
        q0: (n,) joints the arm holds at the start.
        max_rate_change: path-clock slew bound (1/s), see :class:`PathClock`.
    """

    def __init__(self, robot, join: Callable[[list, list], object], q0: np.ndarray,
                 max_rate_change: float = 2.0, knot_period_s: float | None = KNOT_PERIOD_S,
                 predict: bool = True):
        self.robot = robot
        self.knot_period_s = knot_period_s  # None: sample the plan at every bus cycle
        #: False: every cycle's reference computed on its own (blocks of one cycle), the
        #: reference the block prediction must reproduce
        self.predict = predict
        self._join = join
        self._chains: list[_Chain] = []
        self._entries: dict[int, Entry] = {}
        self._ids = itertools.count(1)
        self.clock = PathClock(1.0, max_rate_change)
        self.hold_q = np.array(q0, dtype=float)
        self._zero = np.zeros_like(self.hold_q)
        self.locked = False
        self._cancel_pending: bool | None = None  # True = all, False = current
        self.now = 0.0
        self._commanded_pose: np.ndarray | None = None
        self._commanded_q = self.hold_q
        #: id(segment) -> (segment, end joints, end and start poses): a segment the plan cache
        #: serves again (a cyclic program's moves) is not sampled again
        self._ends: dict[int, tuple] = {}

    # -- submitting -----------------------------------------------------------------------------
    @property
    def end_q(self) -> np.ndarray:
        """Joints where the last queued motion ends (the start of the next plan)."""
        if self._chains:
            return self._chains[-1].entries[-1].target_q
        return self.hold_q

    @property
    def idle(self) -> bool:
        """No motion running or queued."""
        return not self._chains

    def submit(self, segment, fly, term: Termination, payload: dict | None = None) -> int:
        """Queue a planned segment (starting at :attr:`end_q`); returns the motion id."""
        ends = self._ends.get(id(segment))
        if ends is None or ends[0] is not segment:
            end = segment.sample(segment.duration)
            start = segment.sample(0.0)
            target_pose = end.pose if end.pose is not None else self.robot.fk(end.q)
            start_pose = start.pose if start.pose is not None else self.robot.fk(start.q)
            ends = (segment, np.array(end.q), target_pose, start_pose)
            if len(self._ends) >= 256:
                self._ends.clear()
            self._ends[id(segment)] = ends
        _seg, end_q, target_pose, start_pose = ends
        entry = Entry(next(self._ids), segment, fly, term, end_q.copy(), target_pose.copy(),
                      start_pose.copy(), payload=payload or {})
        self._entries[entry.id] = entry
        last = self._chains[-1] if self._chains else None
        if last is not None and last.entries[-1].fly is not None and self._try_extend(last, entry):
            return entry.id
        self._chains.append(self._make_chain([entry]))
        return entry.id

    def _make_chain(self, entries: list[Entry]) -> _Chain:
        segs = [e.segment for e in entries]
        flys = [e.fly for e in entries[:-1]]
        traj = self._join(segs, flys) if len(segs) > 1 else segs[0]
        chain = _Chain(entries, traj)
        self._time_entries(chain)
        return chain

    def _time_entries(self, chain: _Chain) -> None:
        traj = chain.trajectory
        offsets = getattr(traj, "offsets", (0.0,))
        segments = getattr(traj, "segments", (traj,))
        for e, off, seg in zip(chain.entries, offsets, segments, strict=True):
            e.t_start, e.t_end = float(off), float(off) + float(seg.duration)

    def _try_extend(self, chain: _Chain, entry: Entry) -> bool:
        active = chain is self._chains[0] and chain.entries[0].state is not EntryState.PENDING
        candidate = self._make_chain([*chain.entries, entry])
        if active:
            # the part already executed (and one cycle ahead) must not change
            tau = self.clock.tau
            ts = np.array([tau, tau + 0.01])
            old = chain.trajectory.sample_many(ts)
            new = candidate.trajectory.sample_many(ts)
            if (np.abs(old.q - new.q).max() > 1e-9 or np.abs(old.qd - new.qd).max() > 1e-9
                    or any(e.state is EntryState.SETTLING for e in chain.entries)):
                return False
        chain.entries = candidate.entries
        chain.trajectory = candidate.trajectory
        self._time_entries(chain)
        return True

    # -- control --------------------------------------------------------------------------------
    def reset(self, q: np.ndarray) -> None:
        """Forget every queued motion (marked CANCELLED) and hold at joints ``q`` (n,) — after
        a fault or an E-STOP, where the arm stopped is not where the plan was."""
        for chain in self._chains:
            for e in chain.entries:
                if e.state is not EntryState.DONE:
                    e.state, e.ended_at = EntryState.CANCELLED, self.now
        self._chains.clear()
        self._cancel_pending = None
        self.hold_q = np.array(q, dtype=float)
        self._commanded_q = self.hold_q
        self._commanded_pose = None
        self.clock.reset()
        self.clock.start()

    def hold(self) -> None:
        """HOLD: decelerate on the path."""
        self.clock.hold()

    def start(self) -> None:
        """START / RESUME after a HOLD."""
        self.clock.start()

    def set_override(self, fraction: float) -> None:
        """Pendant override ($ARM_OVR / 100) applied online by time scaling."""
        self.clock.set_override(fraction)

    def cancel(self, all_motions: bool) -> None:
        """CANCEL CURRENT / CANCEL ALL: stop on the path, then drop the motion(s)."""
        self._cancel_pending = all_motions or bool(self._cancel_pending)
        if self._chains and self._chains[0].entries[0].state is not EntryState.PENDING:
            self.clock.hold()
        else:
            self._drop_cancelled()

    def _drop_cancelled(self) -> None:
        if self._cancel_pending is None:
            return
        drop = self._chains if self._cancel_pending else self._chains[:1]
        for chain in drop:
            for e in chain.entries:
                if e.state not in (EntryState.DONE,):
                    e.state = EntryState.CANCELLED
                    e.ended_at = self.now
        self._chains = [] if self._cancel_pending else self._chains[1:]
        self._cancel_pending = None
        self._restart_from_hold()
        self.clock.reset()
        self.clock.start()

    def _restart_from_hold(self) -> None:
        """After CANCEL CURRENT: the next queued motion was planned from the end of the one
        dropped, but the arm stopped where it was (:attr:`hold_q`). Re-plan that motion from
        there (its entry's ``payload["replan"]``: start joints (n,) rad -> segment, or None when
        the planner refuses that start; given by whoever submitted it; the target stays the
        same), as a controller starts the next motion from the current position. A motion that
        cannot be re-planned is cancelled too: never start with a jump."""
        while self._chains:
            chain = self._chains[0]
            first = chain.entries[0]
            start_q = np.asarray(first.segment.sample(0.0).q, dtype=float)
            if np.abs(start_q - self.hold_q).max() <= RESTART_TOL_RAD:
                return
            replan = first.payload.get("replan")
            segment = replan(self.hold_q.copy()) if replan is not None else None
            if segment is not None:
                start = segment.sample(0.0)
                end = segment.sample(segment.duration)
                first.segment = segment
                first.start_pose = (start.pose if start.pose is not None
                                    else self.robot.fk(start.q)).copy()
                first.target_q = np.array(end.q, dtype=float)
                first.target_pose = (end.pose if end.pose is not None
                                     else self.robot.fk(end.q)).copy()
                self._chains[0] = self._make_chain(chain.entries)
                return
            for e in chain.entries:
                e.state, e.ended_at = EntryState.CANCELLED, self.now
            self._chains.pop(0)

    # -- stepping -------------------------------------------------------------------------------
    def reference(self, dt: float, now: float, measured_q: np.ndarray,
                  leads: tuple[float, ...] = ()) -> tuple[Reference, tuple[Reference, ...]]:
        """Advance by dt (s) at virtual time ``now``; return the reference at ``now`` and at each
        of ``leads`` seconds later (the servo's known latencies), with path-time scaling."""
        self.now = now
        if not self._chains or (self.locked and self._chains[0].entries[0].state is \
                EntryState.PENDING):
            held = Reference(self.hold_q, self._zero, self._zero)
            return held, tuple(held for _ in leads)
        chain = self._chains[0]
        first = chain.entries[0]
        if first.state is EntryState.PENDING:
            self.clock.reset()
            first.state = EntryState.RUNNING
            first.started_at = now
        pt = self.clock.advance(dt)
        leads = tuple(leads)
        blk = chain.block
        k = blk.next if blk is not None else 0
        if (blk is None or k >= len(blk.steps) or blk.trajectory is not chain.trajectory
                or blk.dt != dt or blk.leads != leads or not _same_step(blk.steps[k], pt)):
            if not self.predict:
                chain.block_size = 1
            elif blk is not None:  # ended early: start small again; used up: predict further
                used_up = k >= len(blk.steps)
                chain.block_size = min(2 * chain.block_size, BLOCK_MAX) if used_up else BLOCK_MIN
            blk = chain.block = self._predict(chain, pt, dt, leads)
            k = 0
        blk.next = k + 1
        (chain.knot_grid, chain.knots), chain.knots_of = blk.knots[k], chain.trajectory
        q, qd, qdd = blk.q[k], blk.qd[k], blk.qdd[k]  # rows (n,): now, then each lead
        # kept for progress() and the path-error figure: no second sampling per cycle
        self._commanded_pose = blk.pose[k] if blk.pose is not None else None
        self._commanded_q = q[0]
        count = len(leads) + 1
        if pt.rate == 1.0 and pt.rate_dot == 0.0:  # path time = time: the plan as it is
            refs = tuple(Reference(q[j], qd[j], qdd[j]) for j in range(count))
        else:
            refs = tuple(
                Reference(q[j], pt.rate * qd[j], pt.rate**2 * qdd[j] + pt.rate_dot * qd[j])
                for j in range(count))
        self._update_states(chain, pt.tau, now, measured_q)
        if self._cancel_pending is not None and self.clock.stopped:
            self.hold_q = refs[0].q.copy()
            self._drop_cancelled()
        return refs[0], refs[1:]

    def plan_block(self, dt: float, count: int, leads: tuple[float, ...] = ()
                   ) -> QueueBlock | None:
        """The references :meth:`reference` would give at the coming ``count`` cycles of
        ``dt`` s (at most), computed at once and without changing the queue (the caller runs
        them, then :meth:`commit_block` the ones it ran).

        Only a stretch whose references do not depend on the measured joints and in which no
        motion changes state: the queue idle (or locked before its motion), or the running
        chain's path clock stepping on short of the next path time at which a motion starts,
        blends into the next or reaches its end (settling judges measured positions), with no
        CANCEL pending. Returns None when the very next cycle is not such a cycle."""
        leads = tuple(leads)
        if count < 1:
            return None
        if not self._chains or (self.locked and self._chains[0].entries[0].state is
                                EntryState.PENDING):
            return QueueBlock(count, dt, leads, None, None, None, None, None, None)
        chain = self._chains[0]
        entries = chain.entries
        if entries[0].state is EntryState.PENDING or self._cancel_pending is not None:
            return None  # a motion starting (the clock restarts), or a stop to drop
        # the first path time at which _update_states would change a motion's state
        last = len(entries) - 1
        marks = []
        for k, e in enumerate(entries):
            if e.state is EntryState.PENDING:
                marks.append(e.t_start)
            elif e.state is EntryState.RUNNING:
                marks.append(e.t_end if k < last else chain.trajectory.duration - 1e-12)
            elif e.state is EntryState.SETTLING:
                return None  # judged on the measured joints every cycle
        mark = min(marks, default=math.inf)
        taus, rates, dots = copy.copy(self.clock).advance_many(dt, count)
        past = np.flatnonzero(taus >= mark)
        size = int(past[0]) if len(past) else count
        if size == 0:
            return None
        taus, rates, dots = taus[:size], rates[:size], dots[:size]
        q, qd, qdd, pose, grids = self._rows(chain, taus, rates, leads)
        plain = (rates == 1.0) & (dots == 0.0)
        if not plain.all():  # path-time scaling, each row as reference() scales its cycle
            at = np.flatnonzero(~plain)
            r = rates[at][:, None, None]
            r2 = np.array([x**2 for x in rates[at].tolist()])[:, None, None]
            qd_at = qd[at]
            qd, qdd = qd.copy(), qdd.copy()
            qd[at] = r * qd_at
            qdd[at] = r2 * qdd[at] + dots[at][:, None, None] * qd_at
        return QueueBlock(size, dt, leads, chain, (taus, rates, dots, grids), q, qd, qdd, pose)

    def _rows(self, chain: _Chain, taus: np.ndarray, rates: np.ndarray, leads: tuple) -> tuple:
        """The un-scaled references of the cycles at path times ``taus`` and rates ``rates``
        (k,): q, q̇, q̈ (k, 1 + leads, n) — the exact plan at τ, then the set-points at
        τ + r·lead between the knots (or exact without knots) — the plan's pose (k, 4, 4) or
        None, and the knot grids in use: [(first cycle, grid, knots)]. The grids follow
        :meth:`_knots`'s rule cycle by cycle (a new grid at the first cycle whose set-points
        leave the grid in use); the knots of a grid give the same floats whatever window of
        it a cycle would have used, so each run of cycles on one grid is evaluated at once."""
        traj = chain.trajectory
        size, width = len(taus), len(leads) + 1
        if not (self.knot_period_s and leads):
            times = np.concatenate([taus[:, None], taus[:, None] + rates[:, None]
                                    * np.array(leads)[None, :]], axis=1)
            flat = traj.sample_many(times.reshape(-1))
            n = flat.q.shape[1]
            q, qd, qdd = (a.reshape(size, width, n) for a in (flat.q, flat.qd, flat.qdd))
            pose = None if flat.pose is None else flat.pose.reshape(size, width, 4, 4)[:, 0]
            return q, qd, qdd, pose, []
        exact = traj.sample_many(taus)
        n = exact.q.shape[1]
        q = np.empty((size, width, n))
        qd, qdd = np.empty_like(q), np.empty_like(q)
        q[:, 0], qd[:, 0], qdd[:, 0] = exact.q, exact.qd, exact.qdd
        lead_t = taus[:, None] + rates[:, None] * np.array(leads)[None, :]  # τ + r·lead
        lo, hi = lead_t.min(axis=1), lead_t.max(axis=1)
        grid = chain.knot_grid if chain.knots_of is traj else None
        grids = []
        k = 0
        while k < size:
            if grid is None or lo[k] < grid.t[0] or hi[k] > grid.t[-1]:
                grid = self._grid(chain, float(lo[k]), float(hi[k]))
            leave = (lo[k + 1:] < grid.t[0]) | (hi[k + 1:] > grid.t[-1])
            end = k + 1 + (int(np.argmax(leave)) if leave.any() else len(leave))
            knots = grid.whole()
            ts = lead_t[k:end].reshape(-1)
            kq, kqd, kqdd = (_evaluate_few(knots, ts) if width <= 5 else
                             _evaluate(knots, ts.tolist(), width - 1))
            rows = (end - k, width - 1, n)
            q[k:end, 1:], qd[k:end, 1:] = kq.reshape(rows), kqd.reshape(rows)
            qdd[k:end, 1:] = kqdd.reshape(rows)
            grids.append((k, grid, knots))
            k = end
        return q, qd, qdd, exact.pose, grids

    def commit_block(self, block: QueueBlock, count: int, now: float) -> None:
        """The queue as ``count`` :meth:`reference` calls would have left it: the first
        ``count`` cycles of ``block`` (from :meth:`plan_block`, nothing changed since) ran,
        the last at virtual time ``now`` (s)."""
        if count < 1:
            return
        self.now = now
        chain, blk = block.chain, block.block
        if chain is None:
            return  # idle: the hold reference, nothing moves
        taus, rates, dots, grids = blk
        clock = self.clock
        j = count - 1
        clock.tau, clock.rate, clock.rate_dot = float(taus[j]), float(rates[j]), float(dots[j])
        chain.block = None  # the next cycle predicts anew
        if grids:
            _first, grid, knots = next(g for g in reversed(grids) if g[0] <= j)
            chain.knot_grid, chain.knots, chain.knots_of = grid, knots, chain.trajectory
        self._commanded_pose = block.pose[j] if block.pose is not None else None
        self._commanded_q = block.q[j, 0]

    def _predict(self, chain: _Chain, pt: PathTime, dt: float, leads: tuple) -> _Block:
        """The block of the coming ``chain.block_size`` cycles from this cycle's clock step
        ``pt``: the clock's next steps from a copy of it, the exact plan at each τ and the
        lead set-points at τ + r·lead (interpolated between the knots, or exact without
        knots), with the same arithmetic as one cycle at a time."""
        clock = copy.copy(self.clock)
        steps = [pt, *(clock.advance(dt) for _ in range(chain.block_size - 1))]
        return self._block_of(chain, steps, dt, leads)

    def _block_of(self, chain: _Chain, steps: list, dt: float, leads: tuple) -> _Block:
        """The block of the cycles whose path-clock steps are ``steps`` (see :meth:`_predict`),
        the knots chosen from the chain's, as cycle-by-cycle sampling would choose them."""
        traj = chain.trajectory
        size, width = len(steps), len(leads) + 1
        # the times of each cycle: τ, then τ + r·lead (Python floats, as a cycle computes them)
        times = [[p.tau, *(p.tau + p.rate * lead for lead in leads)] for p in steps]
        knots = [(chain.knot_grid, chain.knots) if chain.knots_of is traj else (None, None)
                 ] * size
        if self.knot_period_s and leads:
            exact = traj.sample_many(np.array([row[0] for row in times]))
            q = np.empty((size, width, exact.q.shape[1]))
            qd, qdd = np.empty_like(q), np.empty_like(q)
            q[:, 0], qd[:, 0], qdd[:, 0] = exact.q, exact.qd, exact.qdd
            current = knots[0]
            start = 0
            for k in range(size + 1):  # runs of cycles on one knot block, evaluated together
                block = self._knots(chain, current, times[k][1:]) if k < size else None
                if k == size or block is not current:
                    if k > start and current[1] is not None:
                        lead_t = [t for row in times[start:k] for t in row[1:]]
                        kq, kqd, kqdd = _evaluate(current[1], lead_t, width - 1)
                        rows = (k - start, width - 1, -1)
                        q[start:k, 1:] = kq.reshape(rows)
                        qd[start:k, 1:] = kqd.reshape(rows)
                        qdd[start:k, 1:] = kqdd.reshape(rows)
                    start, current = k, block
                if k < size:
                    knots[k] = block
            pose = exact.pose
        else:
            flat = traj.sample_many(np.array(times).reshape(-1))
            n = flat.q.shape[1]
            q, qd, qdd = (a.reshape(size, width, n) for a in (flat.q, flat.qd, flat.qdd))
            pose = None if flat.pose is None else flat.pose.reshape(size, width, 4, 4)[:, 0]
        return _Block(traj, dt, leads, steps, q, qd, qdd, pose, knots)

    def _knots(self, chain: _Chain, current: tuple, taus: list) -> tuple:
        """The knots (path time) covering ``taus`` (floats, s), as (grid, knots): ``current``
        (the chain's; (None, None) when its trajectory changed: a motion joined in), or anew
        when the path time left them.

        The knot times are those of a block of ``KNOT_BLOCK`` periods from the period the path
        time is in (with the motions' joins as knots too), a new block only when the path time
        leaves the block (:class:`_KnotGrid`); of a block only a window around the path time is
        sampled, growing while the path time runs on through it (a perfect servo's skipped
        cycles jump far ahead: a whole block sampled for each jump would be wasted). A window's
        polynomials are the block's: the same knots, the same floats."""
        grid, knots = current
        lo, hi = min(taus), max(taus)
        if grid is None or lo < grid.t[0] or hi > grid.t[-1]:
            grid = self._grid(chain, lo, hi)
            return grid, grid.window(lo, hi, None)
        # inside the grid: the window in use serves when it holds the times strictly inside
        # (the knot polynomial they fall in is the grid's), or it ends where the grid ends
        if knots is not None and knots.t[0] <= lo and (
                hi < knots.t[-1] or knots.t[-1] == grid.t[-1]):
            return current
        return grid, grid.window(lo, hi, knots)

    def _grid(self, chain: _Chain, lo: float, hi: float) -> _KnotGrid:
        """The knot grid of ``KNOT_BLOCK`` periods from the period path time ``lo`` (s) is in,
        at least to ``hi``, the motions' joins as knots too."""
        period = self.knot_period_s
        start = math.floor(max(float(lo), 0.0) / period) * period
        end = max(start + KNOT_BLOCK * period, float(hi))
        breaks = [e.t_start for e in chain.entries] + [e.t_end for e in chain.entries]
        return _KnotGrid(chain.trajectory, end, period, start, np.array(breaks))

    def _update_states(self, chain: _Chain, tau: float, now: float, measured_q: np.ndarray) -> None:
        duration = chain.trajectory.duration
        for k, e in enumerate(chain.entries):
            if e.state is EntryState.PENDING and tau >= e.t_start:
                e.state, e.started_at = EntryState.RUNNING, now
            if e.state is EntryState.RUNNING and k < len(chain.entries) - 1 and tau >= e.t_end:
                e.state, e.ended_at = EntryState.DONE, now  # blended into the next motion
        last = chain.entries[-1]
        if last.state is EntryState.RUNNING and tau >= duration - 1e-12:
            last.state = EntryState.SETTLING
            last.settle_started = now
        if last.state is EntryState.SETTLING and self._settled(last, measured_q, now):
            for e in chain.entries:
                if e.state is not EntryState.DONE:
                    e.state, e.ended_at = EntryState.DONE, now
            self.hold_q = last.target_q.copy()
            self._chains.pop(0)
            self.clock.reset()

    def _settled(self, e: Entry, measured_q: np.ndarray, now: float) -> bool:
        term = e.term
        if term.type in JOINT_TOLERANCE:
            e.arrival_error = float(np.abs(measured_q - e.target_q).max())
            ok = e.arrival_error <= JOINT_TOLERANCE[term.type]
        else:
            tcp = self.robot.fk(measured_q)
            e.arrival_error = float(np.linalg.norm(tcp[:3, 3] - e.target_pose[:3, 3]))
            ok = e.arrival_error <= term.tolerance or term.type is TermType.NOSETTLE
        if not ok and now - e.settle_started >= term.timeout:
            e.settle_timed_out = True
            return True
        return ok

    # -- queries --------------------------------------------------------------------------------
    def entries(self) -> list[Entry]:
        """Every motion submitted so far, in order."""
        return list(self._entries.values())

    def queued(self) -> list[Entry]:
        """The motions of the queued chains (running one first), in order: every motion not
        ended yet, and the ones already blended through in the running chain."""
        return [e for chain in self._chains for e in chain.entries]

    def planned(self) -> tuple[object, ...]:
        """The trajectories queued now, running one first (each sampled from its own t = 0);
        a new tuple each call, safe to read from another thread (the 3-D view does)."""
        return tuple(chain.trajectory for chain in self._chains)

    def entry(self, motion_id: int) -> Entry:
        """The entry of a submitted motion id."""
        return self._entries[motion_id]

    def progress(self, motion_id: int) -> tuple[EntryState, float, float, float, float]:
        """(state, elapsed s, remaining s, travelled m, to go m) of a motion."""
        e = self._entries[motion_id]
        if e.state in (EntryState.PENDING,):
            dist = float(np.linalg.norm(e.target_pose[:3, 3] - e.start_pose[:3, 3]))
            return e.state, 0.0, e.t_end - e.t_start, 0.0, dist
        if e.state in (EntryState.DONE, EntryState.CANCELLED):
            dist = float(np.linalg.norm(e.target_pose[:3, 3] - e.start_pose[:3, 3]))
            return e.state, e.t_end - e.t_start, 0.0, dist, 0.0
        tau = self.clock.tau
        tcp = self.current_trajectory_pose()[:3, 3]
        travelled = float(np.linalg.norm(tcp - e.start_pose[:3, 3]))
        to_go = float(np.linalg.norm(e.target_pose[:3, 3] - tcp))
        return (e.state, max(0.0, tau - e.t_start), max(0.0, e.t_end - tau), travelled, to_go)

    def current_trajectory_pose(self) -> np.ndarray | None:
        """Commanded TCP pose (4, 4) of the running chain at the present path time, or None."""
        if not self._chains or self._chains[0].entries[0].state is EntryState.PENDING:
            return None
        if self._commanded_pose is None:
            self._commanded_pose = self.robot.fk(self._commanded_q)
        return self._commanded_pose


def _same_step(a: PathTime, b: PathTime) -> bool:
    """The clock made the predicted step (the same floats)."""
    return a.tau == b.tau and a.rate == b.rate and a.rate_dot == b.rate_dot


def _evaluate(knots: Knots, ts: list, per_cycle: int) -> tuple[np.ndarray, ...]:
    """q, q̇, q̈ (k, n) at ``ts`` (k floats, ``per_cycle`` per cycle) with the arithmetic
    :meth:`Knots.evaluate` gives one cycle: its few-point evaluation (a bus cycle's two or
    three set-points) for all of them at once — each time's row is the same floats."""
    if per_cycle <= 4:
        return _evaluate_few(knots, ts)
    rows = [knots.evaluate(np.array(ts[i:i + per_cycle])) for i in range(0, len(ts), per_cycle)]
    return tuple(np.concatenate([r[d] for r in rows]) for d in range(3))


def _evaluate_few(knots: Knots, ts: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, q̇, q̈ (k, n) at ``ts`` (k floats, s): :meth:`Knots._evaluate_few` (a bus cycle's
    set-points: the same floats as the servo side's per-cycle evaluation), its scalar set-up
    element-wise over all the times at once — the same operations in the same order, so each
    row is the same floats, however many cycles a block evaluates."""
    if len(ts) <= 4:
        return knots._evaluate_few(list(ts))
    tk = knots.t
    t = np.asarray(ts, dtype=float)
    # bisect_right(tk, t) - 1 within [0, m - 2]
    j = np.minimum(np.maximum(np.searchsorted(tk, t, side="right") - 1, 0), len(tk) - 2)
    h = tk[j + 1] - tk[j]
    s = np.minimum(np.maximum((t - tk[j]) / h, 0.0), 1.0)
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    g, g2 = 1.0 / h, 1.0 / (h * h)
    rows = np.zeros((len(t), 3, 6))
    rows[:, 0, 0] = 1.0
    rows[:, 0, 1], rows[:, 0, 2], rows[:, 0, 3] = s, s2, s3
    rows[:, 0, 4], rows[:, 0, 5] = s4, s4 * s
    rows[:, 1, 1] = g
    rows[:, 1, 2], rows[:, 1, 3] = 2.0 * s * g, 3.0 * s2 * g
    rows[:, 1, 4], rows[:, 1, 5] = 4.0 * s3 * g, 5.0 * s4 * g
    rows[:, 2, 2], rows[:, 2, 3] = 2.0 * g2, 6.0 * s * g2
    rows[:, 2, 4], rows[:, 2, 5] = 12.0 * s2 * g2, 20.0 * s3 * g2
    out = rows @ knots._coef[j]  # (k, 3, n)
    return out[:, 0], out[:, 1], out[:, 2]
