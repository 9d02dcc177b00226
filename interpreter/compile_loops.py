"""WHILE, REPEAT and FOR: the loops, and the fused forms a busy loop runs in (issue 12).

Every loop charges one unit of the program's time slice per iteration (``Runtime.slice_left``,
see :class:`interpreter.runtime.Runtime` ``budget``) and ends the slice when it is used up. The
general form runs its body as a generator (it may wait, and in single-step mode it yields before
each statement). Outside single-step mode a body that cannot wait runs as a plain call (the
block's ``plain``), and two fused forms go further, both exact:

- **invariant condition** (WHILE, REPEAT): when the condition reads nothing the body writes
  (literals, constants, variables the body does not assign, ``$TIMER[k]``, which only the
  clock moves, and the clock stands still within a step) and the body is made of simple
  statements (assignments to variables of pure expressions, IF of those), the condition has
  the same value at every iteration of a slice: it is evaluated once per slice (REPEAT: after
  the slice's first iteration) and the body runs the slice's iterations back to back;
- **closed-form counters**: when such a body is nothing but counters (``n := n + k``, distinct
  INTEGER variables), the slice's ``m`` iterations are ``n + m·k`` at once when every counter
  is an integer and stays in range (the range is convex: the iterations in between are in range
  too); otherwise the iterations run one by one and report the uninitialized variable or the
  overflow at the iteration, line and column the general form reports it.

Between two slices such a loop with closed-form counters (or an empty body) is *parked*: it
leaves its :class:`~interpreter.spin.Spin` on the program run, so the runtime can tell which of
the coming ticks it only counts through and the control unit can run the servo through them in
long blocks (``Runtime.spin_until`` / ``skip_ticks``, interpreter/spin.py).

:data:`FUSE` (True) turns the fused forms and the plain-call bodies off when False: the tests
compare both on random programs.
"""

from __future__ import annotations

from vrc.interpreter import ast as A
from vrc.interpreter.compile_base import (
    _SLICE_YIELD,
    INT_MAX,
    INT_MIN,
    _as_gen,
    _int_of,
    _run_hoists,
)
from vrc.interpreter.spin import Spin
from vrc.interpreter.sysvars import CONSTANTS, TIMER

#: compile the fused loop forms (the general forms when False: the tests' reference)
FUSE = True

#: what a ``$TIMER[k]`` read depends on besides the clock: the timers, which a simple statement
#: never sets (an assignment to ``$TIMER[k]`` is not a simple statement)
_TIMERS = ("TIMER",)


class LoopMixin:
    """Compiles WHILE, REPEAT and FOR."""

    def s_For(self, s: A.For, scope):
        start, stop = self.expr(s.start, scope), self.expr(s.stop, scope)
        get = self.expr(A.Name(s.var, s.var_span), scope)
        setv = self.setter(A.Name(s.var, s.var_span), scope)
        w, body = self.block(s.body, scope)
        step = -1 if s.down else 1
        span = s.span
        gbody = _as_gen(w, body)
        plain = getattr(gbody, "plain", None) if FUSE else None
        if plain is None:
            def for_gen(fr):
                a, b = _int_of(start(fr), span), _int_of(stop(fr), span)
                setv(fr, a)
                rt = fr.rt
                while (get(fr) <= b) if step > 0 else (get(fr) >= b):
                    yield from gbody(fr)
                    nxt = get(fr) + step
                    if not INT_MIN <= nxt <= INT_MAX:
                        return
                    setv(fr, nxt)
                    rt.slice_left -= 1
                    if rt.slice_left <= 0:
                        yield _SLICE_YIELD

            return True, for_gen

        def for_plain(fr):
            # as for_gen; outside single-step mode the slice's iterations with the slice
            # counted in a local (see _while_plain)
            a, b = _int_of(start(fr), span), _int_of(stop(fr), span)
            setv(fr, a)
            rt, run = fr.rt, fr.run
            while True:
                if run.stepping:
                    if not ((get(fr) <= b) if step > 0 else (get(fr) >= b)):
                        return
                    yield from gbody(fr)
                    nxt = get(fr) + step
                    if not INT_MIN <= nxt <= INT_MAX:
                        return
                    setv(fr, nxt)
                    rt.slice_left -= 1
                    if rt.slice_left <= 0:
                        yield _SLICE_YIELD
                    continue
                left = rt.slice_left
                try:
                    while True:
                        if not ((get(fr) <= b) if step > 0 else (get(fr) >= b)):
                            return
                        plain(fr)
                        nxt = get(fr) + step
                        if not INT_MIN <= nxt <= INT_MAX:
                            return
                        setv(fr, nxt)
                        left -= 1
                        if left <= 0:
                            break
                finally:
                    rt.slice_left = left
                yield _SLICE_YIELD

        return True, for_plain

    def s_While(self, s: A.While, scope):
        cond, hoists = self.hoisted(lambda: self.cond(s.cond, scope, "WHILE"))
        w, body = self.block(s.body, scope)
        if hoists:
            hbody = _as_gen(w, body)

            def while_hoisted(fr):
                rt = fr.rt
                while True:
                    yield from _run_hoists(fr, hoists)
                    if not cond(fr):
                        return
                    yield from hbody(fr)
                    rt.slice_left -= 1
                    if rt.slice_left <= 0:
                        yield _SLICE_YIELD

            return True, while_hoisted
        if not w:  # (a condition action's loop: a plain body)
            def while_fast(fr):
                rt = fr.rt
                while cond(fr):
                    body(fr)
                    rt.slice_left -= 1
                    if rt.slice_left <= 0:
                        yield _SLICE_YIELD

            return True, while_fast
        gbody = _as_gen(w, body)
        plain = getattr(gbody, "plain", None)
        if plain is None:
            def while_gen(fr):
                rt = fr.rt
                while cond(fr):
                    yield from gbody(fr)
                    rt.slice_left -= 1
                    if rt.slice_left <= 0:
                        yield _SLICE_YIELD

            return True, while_gen
        if not FUSE:
            return True, _while_plain_reference(cond, gbody, plain)
        if _invariant(self, s.cond, s.body, scope):
            counters = _counters(gbody)
            return True, _while_invariant(cond, gbody, plain, counters,
                                          _spin(cond, False, gbody, counters))
        return True, _while_plain(cond, gbody, plain)

    def s_Repeat(self, s: A.Repeat, scope):
        cond, hoists = self.hoisted(lambda: self.cond(s.cond, scope, "UNTIL"))
        w, body = self.block(s.body, scope)
        gbody = _as_gen(w, body)
        plain = getattr(gbody, "plain", None) if FUSE and not hoists else None
        if plain is not None and _invariant(self, s.cond, s.body, scope):
            counters = _counters(gbody)
            return True, _repeat_invariant(cond, gbody, plain, counters,
                                           _spin(cond, True, gbody, counters))

        def repeat(fr):
            rt, run = fr.rt, fr.run
            while True:
                if plain is not None and not run.stepping:
                    plain(fr)
                else:
                    yield from gbody(fr)
                if hoists:
                    yield from _run_hoists(fr, hoists)
                if cond(fr):
                    return
                rt.slice_left -= 1
                if rt.slice_left <= 0:
                    yield _SLICE_YIELD

        return True, repeat


def _while_plain_reference(cond, gbody, plain):
    """The plain-body loop as it was before the fused forms (the tests' reference)."""

    def while_plain(fr):
        rt, run = fr.rt, fr.run
        while cond(fr):
            if run.stepping:
                yield from gbody(fr)
            else:
                plain(fr)
            rt.slice_left -= 1
            if rt.slice_left <= 0:
                yield _SLICE_YIELD

    return while_plain


def _while_plain(cond, gbody, plain):
    """A loop whose body cannot wait: outside single-step mode (which only changes between
    steps, never within a slice) the slice's iterations run with the slice counted in a local,
    written back however the loop is left (its end, the slice's end, an error, GOTO, RETURN).
    A plain body runs no loop of its own (a loop is a generator statement), so nothing else
    counts the slice meanwhile."""

    fns, leaves = getattr(gbody, "fns", ()), getattr(gbody, "leaves", ())
    if len(fns) == 1 and leaves[0]:
        # one statement that sets no line itself: its line once per slice, its call direct
        return _while_single(cond, gbody, fns[0], gbody.lines[0])

    def while_plain(fr):
        rt, run = fr.rt, fr.run
        while True:
            if run.stepping:
                if not cond(fr):
                    return
                yield from gbody(fr)
                rt.slice_left -= 1
                if rt.slice_left <= 0:
                    yield _SLICE_YIELD
                continue
            left = rt.slice_left
            try:
                while cond(fr):
                    plain(fr)
                    left -= 1
                    if left <= 0:
                        break
                else:
                    return
            finally:
                rt.slice_left = left
            yield _SLICE_YIELD

    return while_plain


def _while_single(cond, gbody, f0, line0: int):
    """:func:`_while_plain` of a body of one plain statement ``f0`` at line ``line0``."""

    def while_single(fr):
        rt, run = fr.rt, fr.run
        while True:
            if run.stepping:
                if not cond(fr):
                    return
                yield from gbody(fr)
                rt.slice_left -= 1
                if rt.slice_left <= 0:
                    yield _SLICE_YIELD
                continue
            left = rt.slice_left
            try:
                if not cond(fr):
                    return
                run.line = line0
                while True:
                    f0(fr)
                    left -= 1
                    if left <= 0:
                        break
                    if not cond(fr):
                        return
            finally:
                rt.slice_left = left
            yield _SLICE_YIELD

    return while_single


def _while_invariant(cond, gbody, plain, counters, spin):
    """A loop whose condition cannot change within a slice (see the module): tested once per
    slice, then the slice's ``max(slice_left, 1)`` iterations (what the general form runs before
    it yields) back to back, or at once by ``counters`` (None: no closed form). ``spin`` (None:
    not such a body) is left on the program run while the loop is parked at a slice's end
    (``ProgramRun.spin``: the runtime may then apply quiet ticks at once, interpreter/spin.py)."""

    def while_invariant(fr):
        rt, run = fr.rt, fr.run
        while cond(fr):
            if run.stepping:
                yield from gbody(fr)
                rt.slice_left -= 1
                if rt.slice_left <= 0:
                    yield _SLICE_YIELD
                continue
            n = rt.slice_left
            if n < 1:
                n = 1
            if counters is None or not counters(fr, n):
                _plain_times(fr, plain, n)
            rt.slice_left -= n
            if spin is not None:  # parked while it yields (no other loop of the run is)
                run.spin = (spin, fr, len(run.stack))
            yield _SLICE_YIELD
            run.spin = None

    return while_invariant


def _repeat_invariant(cond, gbody, plain, counters, spin):
    """REPEAT whose condition cannot change within a slice: after the slice's first iteration
    the condition is known for the rest of it (false, or the loop has ended), so the other
    ``max(slice_left, 1) - 1`` iterations run back to back (or at once by ``counters``);
    ``spin`` as for :func:`_while_invariant`."""

    def repeat_invariant(fr):
        rt, run = fr.rt, fr.run
        while True:
            if run.stepping:
                yield from gbody(fr)
                if cond(fr):
                    return
                rt.slice_left -= 1
                if rt.slice_left <= 0:
                    yield _SLICE_YIELD
                continue
            n = rt.slice_left
            if n < 1:
                n = 1
            plain(fr)
            if cond(fr):
                return
            rest = n - 1
            if rest and (counters is None or not counters(fr, rest)):
                _plain_times(fr, plain, rest, done=1)
            rt.slice_left -= n
            if spin is not None:  # parked while it yields (no other loop of the run is)
                run.spin = (spin, fr, len(run.stack))
            yield _SLICE_YIELD
            run.spin = None

    return repeat_invariant


def _plain_times(fr, plain, n: int, done: int = 0) -> None:
    """Run the plain body ``plain`` ``n`` times back to back. If an iteration fails, the slice
    is charged with the iterations completed before it (and the ``done`` ones of this slice run
    before the call), as the general form would have counted them, and the error goes on."""
    i = 0
    try:
        for i in range(n):  # noqa: B007 - i is the iterations done, for an error
            plain(fr)
    except BaseException:
        fr.rt.slice_left -= done + i
        raise


def _counters(gbody):
    """``fn(fr, m) -> bool`` that runs ``m`` iterations of a body made only of counters on
    distinct variables (each compiled statement's ``bulk``: ``(read, write, k)``) when all are
    integers and stay in range, True then (False: nothing changed); None for any other body."""
    fns, lines = getattr(gbody, "fns", None), getattr(gbody, "lines", None)
    if not fns or any(getattr(f, "bulk", None) is None for f in fns):
        return None
    incs = tuple(f.bulk for f in fns)
    if len({key for key, *_ in incs}) != len(incs):
        return None  # the same variable counted twice: not worth a closed form
    last = lines[-1]

    def counters(fr, m: int) -> bool:
        new = []
        for _key, read, _write, k in incs:
            a = read(fr)
            if type(a) is not int:
                return False
            v = a + k * m
            if not INT_MIN <= v <= INT_MAX:
                return False
            new.append(v)
        for (_key, _read, write, _k), v in zip(incs, new, strict=True):
            write(fr, v)
        fr.run.line = last
        return True

    counters.incs = incs  # (what a parked loop's quiet ticks advance: interpreter/spin.py)
    return counters


def _spin(cond, until: bool, gbody, counters):
    """The :class:`~interpreter.spin.Spin` of a fused loop whose body is closed-form
    ``counters`` or empty (its iterations change nothing), None for any other body."""
    if counters is not None:
        return Spin(cond, until, counters.incs)
    if getattr(gbody, "fns", None) == ():
        return Spin(cond, until, ())
    return None


# ------------------------------------------------------------ what an expression reads


def _name_key(comp, name: str, scope):
    """What reading ``name`` depends on, resolved as :meth:`ExprMixin.e_Name` resolves it: a
    local ``("L", i)``, a program variable ``("G", NAME)``, nothing for a constant; None for
    anything else (a function, a built-in, an undeclared name)."""
    key = name.upper()
    if key in scope.local_index:
        return ("L", scope.local_index[key])
    extra = getattr(comp, "_consts_extra", None) or {}
    if key in scope.consts or key in extra:
        return ()
    if key in comp.cp.cells:
        return ("G", key)
    if key in comp.cp.consts or key in CONSTANTS:
        return ()
    return None


def _reads(comp, e, scope):
    """The set of what pure expression ``e`` reads (variables, the timers), or None when ``e``
    is not pure (a call, a system variable but ``$TIMER[k]``, an index, a field)."""
    if isinstance(e, A.IntLit | A.RealLit | A.StrLit):
        return frozenset()
    if isinstance(e, A.Paren):
        return _reads(comp, e.expr, scope)
    if isinstance(e, A.Unary):
        return _reads(comp, e.operand, scope)
    if isinstance(e, A.Binary):
        a, b = _reads(comp, e.left, scope), _reads(comp, e.right, scope)
        return None if a is None or b is None else a | b
    if isinstance(e, A.Name):
        key = _name_key(comp, e.name, scope)
        if key is None:
            return None
        return frozenset({key}) if key else frozenset()
    if (isinstance(e, A.Index) and isinstance(e.base, A.SysVar) and e.base.name == TIMER
            and len(e.indices) == 1 and isinstance(e.indices[0], A.IntLit)):
        return frozenset({_TIMERS})
    return None


def _writes(comp, stmts, scope):
    """The set of variables simple statements ``stmts`` assign, or None when one is not simple
    (simple: an assignment of a pure expression to a variable, an IF of a pure condition and
    simple statements)."""
    out: set = set()
    for s in stmts:
        if isinstance(s, A.CycleMark):
            continue
        if isinstance(s, A.Assign):
            t = s.target
            if not isinstance(t, A.Name) or _reads(comp, s.value, scope) is None:
                return None
            key = _name_key(comp, t.name, scope)
            if not key:  # a constant (its setter raises), a routine, an undeclared name
                return None
            out.add(key)
        elif isinstance(s, A.If):
            if _reads(comp, s.cond, scope) is None:
                return None
            for branch in (s.then, s.orelse):
                w = _writes(comp, branch, scope)
                if w is None:
                    return None
                out |= w
        else:
            return None
    return out


def _invariant(comp, cond, body, scope) -> bool:
    """True when WHILE condition ``cond`` has the same value at every iteration of a slice:
    pure, and reading nothing the simple statements of ``body`` write."""
    reads = _reads(comp, cond, scope)
    if reads is None:
        return False
    writes = _writes(comp, body, scope)
    return writes is not None and not (reads & writes)
