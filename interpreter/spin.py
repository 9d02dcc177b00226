"""A fused busy loop parked at the end of its time slice, and the ticks it spends there (issue 12).

A loop like ``WHILE $TIMER[1] < 1000 DO n := n + 1 ENDWHILE`` in its fused form (see
:mod:`interpreter.compile_loops`: a condition the body cannot change, a body of closed-form
counters) does the same thing at every interpolation tick until its condition lets it go: the
step resumes it, the condition holds, the counters advance by the program's slice (its share of
the budget, ``Runtime.budget``) times their increments, and it yields again. Nothing else is
observable: the line stays, nothing is written, nothing waits. So while every other program
waits for a known time, the ticks before the first one at which the loop may do anything else
are quiet, and the control unit may run the servo through them in long blocks; the runtime then
applies them at once (:meth:`Spin.advance`: the counters plus slice × ticks × increment, the
same integers the ticks would have left).

Which ticks are quiet (:meth:`Spin.quiet_ticks`): the condition is evaluated at each coming
tick's time, one by one (it is side-effect free and reads only the clock, constants and
variables the body does not write, so its value at a tick is known ahead; no monotony is
assumed: ``$TIMER[1] MOD 100 < 50`` comes and goes), and the counters' range is checked in
closed form: the tick at which one would leave it runs as a tick, so the overflow is reported
at the iteration, line and column the tick-by-tick run reports it.

:data:`SKIP` (True) lets the runtime report such loops as quiet; False: every tick steps (the
tests' reference).
"""

from __future__ import annotations

from collections.abc import Sequence

from vrc.interpreter.compile_base import INT_MAX, INT_MIN

#: report fused busy loops as quiet between their ticks (False: every tick steps, the reference)
SKIP = True


class Spin:
    """What a fused busy loop does at a tick it is resumed at: ``cond(fr)`` lets it go on while
    true (WHILE) or while false (REPEAT ``until``), then ``incs`` (``(key, read, write, k)``
    each, the counters of ``compile_loops._counters``; empty for an empty body) each advance by
    ``k`` per iteration, ``share`` iterations per tick."""

    __slots__ = ("cond", "incs", "until")

    def __init__(self, cond, until: bool, incs: tuple):
        self.cond = cond
        self.until = until
        self.incs = incs

    def quiet_ticks(self, fr, share: int, times: Sequence[float]) -> int:
        """How many of the ticks at ``times`` (s, the next first) the loop in frame ``fr`` only
        counts through at ``share`` iterations each: its condition keeps it looping at each
        tick's time (the clock, ``rt.now``, set to it while the condition is evaluated and
        restored after) and every counter stays an integer in range. The tick after them is the
        first at which the program may do something else (leave the loop, fail)."""
        limit = len(times)
        for _key, read, _write, k in self.incs:
            a = read(fr)
            if type(a) is not int:
                return 0  # (uninitialized: the loop reports it at its next tick)
            step = k * share
            if step > 0:
                limit = min(limit, (INT_MAX - a) // step)  # the ticks that keep a in range
            elif step < 0:
                limit = min(limit, (a - INT_MIN) // -step)
        rt = fr.rt
        saved = rt.now
        cond, until = self.cond, self.until
        try:
            for i in range(limit):
                rt.now = times[i]
                try:
                    if bool(cond(fr)) is until:
                        return i
                except Exception:  # (an error in the condition: the tick reports it)
                    return i
        finally:
            rt.now = saved
        return limit

    def advance(self, fr, share: int, ticks: int) -> None:
        """Apply ``ticks`` quiet ticks (:meth:`quiet_ticks`) of ``share`` iterations each."""
        if ticks <= 0:
            return
        for _key, read, write, k in self.incs:
            write(fr, read(fr) + k * share * ticks)


def parked(run) -> tuple[Spin, object] | None:
    """(spin, frame) of program run ``run`` when it is parked in a fused busy loop at the end of
    its slice and will resume there at its next step (not single-stepping, no interrupt routine
    above it); None otherwise."""
    at = run.spin
    if at is None or run.stepping or not run.stack or at[2] != len(run.stack):
        return None
    if run.stack[-1][1] is not None:  # (it waits on something: not the loop's slice end)
        return None
    return at[0], at[1]
