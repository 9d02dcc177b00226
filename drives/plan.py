"""The heartbeats and supervision deadlines of a block of steady bus cycles, planned in compiled
code before the block runs (:meth:`vrc.drives.system.DriveSystem.plan_block`).

Which cycles carry a heartbeat of the master (sent at SYNC) and of each drive (sent at the end of
the cycle, ``DriveSystem._supervise``), and the first cycle in which a supervision acts: the
master finding a drive's heartbeat overdue at its feedback, a drive's consumer finding the
master's overdue, or a SYNC gap beyond a drive's SYNC time-out. The decisions are the
cycle-by-cycle path's own comparisons, on the same clock values, in the same order (so the block
ends exactly where that path would act). In Python this planning cost about 0.5 ms per block
(numpy calls per node and per heartbeat); compiled, a few µs whatever the block's length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from vrc.drives.kernel import njit


@dataclass(frozen=True)
class BlockPlan:
    """A planned block (:func:`plan_cycles`): ``limit`` cycles may run; per planned cycle j, the
    master's heartbeat at its SYNC ``master_beats`` (k,) bool and its next due time after it
    ``master_next`` (k,) s; the drives' heartbeats at its end ``drive_beats`` (k, n) bool and
    their next due times after it ``drive_next`` (k, n) s (rows from ``limit`` on unset)."""


    limit: int
    #: (k + 1,) s: the clock at the SYNCs of the cycles and at the end of the last
    times: np.ndarray
    master_beats: np.ndarray
    drive_beats: np.ndarray
    master_next: np.ndarray
    drive_next: np.ndarray
    #: (k,) s: the master's last heartbeat in the block up to SYNC j (NaN: none yet)
    master_seen: np.ndarray
    #: (k, n) s: each drive's last heartbeat in the block up to the end of cycle j (NaN: none)
    drive_seen: np.ndarray


@njit(cache=True, nogil=True)
def plan_cycles(steps, m, h, times, m_period, m_next, m_last, m_timeout, d_period, d_next, d_on,
                sync_timeout, c_axis, c_timeout, c_last, mb, db, m_nxt, d_nxt, m_seen,
                d_seen):  # pragma: no cover - compiled
    """Plan the ``k`` cycles of ``m`` inner steps of ``h`` s from inner step ``steps`` on: their
    SYNC times into ``times`` ((k + 1,) s, the last one the end of the last cycle: the values
    ``DriveSystem.advance`` sets, ``(steps + j·m)·h``). Returns how many may run before a
    supervision acts; fills, for those:

    * ``mb`` (k,) bool: the master sends its heartbeat at SYNC j (every ``m_period`` s, > 0,
      from ``m_next`` s, NaN: at the first SYNC), ``m_nxt`` (k,) its next due time after SYNC j;
    * ``db`` (k, n) bool: axis i's drive sends its heartbeat at the end of cycle j (every
      ``d_period[i]`` s, ≤ 0: none, from ``d_next[i]``; ``d_on[i]`` False: due but silent),
      ``d_nxt`` (k, n) its next due time after cycle j;
    * ``m_seen`` (k,), ``d_seen`` (k, n): the time of the last of those heartbeats up to
      cycle j (NaN: none yet in the block).

    The supervisions: the master's consumer (time-out ``m_timeout`` s) of each drive's
    heartbeat, last seen at ``m_last[i]`` s (NaN: not yet; updated in place with the block's
    beats); the drives' consumers of the master's heartbeat, entry e of axis ``c_axis[e]`` with
    time-out ``c_timeout[e]`` s and last seen ``c_last[e]`` (NaN: not yet; updated in place);
    each drive's SYNC time-out ``sync_timeout[i]`` s against the cycle's length."""
    k = times.shape[0] - 1
    n = d_period.shape[0]
    for j in range(k + 1):
        times[j] = (steps + j * m) * h
    nxt = m_next
    m_cur = math.nan
    d_cur = np.full(n, math.nan)
    for j in range(k):
        t = times[j]
        after = times[j + 1]
        # the master's feedback of cycle j: a drive silent for longer than its time-out
        for i in range(n):
            if t - m_last[i] > m_timeout:  # (NaN: not monitored yet)
                return j
        # the master's heartbeat at this SYNC (CanopenMaster._produce_heartbeat)
        if m_period > 0:
            if math.isnan(nxt):
                mb[j] = True
                nxt = t + m_period
            elif t + 1e-9 >= nxt:
                mb[j] = True
                nxt = max(nxt, t - 1e-9) + m_period
        m_nxt[j] = nxt
        if mb[j]:
            m_cur = t
        m_seen[j] = m_cur
        # the drives' supervision at the end of the cycle: SYNC gap, master's heartbeat
        for i in range(n):
            if after - t > sync_timeout[i] + 1e-12:
                return j
        for e in range(c_axis.shape[0]):
            if mb[j]:
                c_last[e] = t
            if after - c_last[e] > c_timeout[e] + 1e-12:
                return j
        # the drives' heartbeats (DriveNode.check_heartbeats)
        for i in range(n):
            p = d_period[i]
            if p > 0:
                due = after + 1e-12
                if due >= d_next[i]:
                    db[j, i] = d_on[i]
                    while d_next[i] <= due:
                        d_next[i] += p
                    if d_on[i]:
                        m_last[i] = after
                        d_cur[i] = after
            d_nxt[j, i] = d_next[i]
            d_seen[j, i] = d_cur[i]
    return k
