"""Blocks, control flow, routine calls, DELAY / WAIT FOR, semaphores, PULSE and the program
statements (ACTIVATE, DEACTIVATE, PAUSE, UNPAUSE).
"""


from __future__ import annotations

from vrc.interpreter import ast as A
from vrc.interpreter import compile_loops
from vrc.interpreter.compile_base import (
    _SLICE_YIELD,
    EXTERNAL,
    INT_MAX,
    INT_MIN,
    Frame,
    RoutineInfo,
    _as_gen,
    _drain,
    _err,
    _ExitCycle,
    _Goto,
    _init_locals,
    _int_of,
    _is_designator,
    _noop,
    _raiser,
    _Return,
    _run_hoists,
    _Scope,
    _slice_pred,
    _sync_actions,
    _tick,
    _unsupported,
    _waking,
    type_name,
)
from vrc.interpreter.compile_devices import DEVICE_CALLS
from vrc.interpreter.errors import Frame as StackFrame
from vrc.interpreter.errors import PdlRuntimeError, Span
from vrc.interpreter.sysvars import CONSTANTS, PORTS, SYSVARS
from vrc.interpreter.values import (
    UNINIT,
    Semaphore,
    format_value,
)


class StmtMixin:
    """Compiles statement lists and the general statements."""

    def block(self, stmts: tuple, scope: _Scope):
        """Compile a statement list to ``(waits, fn)``.

        Outside condition actions every block is a generator that marks each statement it
        starts (``run.line``, for :meth:`Runtime.current_line`) and, when the program is in
        single-step mode, ends the time slice before each statement after the first one of a
        step (see :meth:`ProgramRun.run`). Condition actions never wait and stay plain calls.
        """
        body = [s for s in stmts if not isinstance(s, A.CycleMark)]
        compiled = [self.stmt(s, scope) for s in body]
        labels = {}
        for k, s in enumerate(body):
            if isinstance(s, A.Label):
                labels[s.name.upper()] = k
        waits = any(w for w, _ in compiled)
        fns = tuple(f for _, f in compiled)
        kinds = tuple(w for w, _ in compiled)
        lines = tuple(s.span.line for s in body)
        n = len(fns)
        if self.in_action and not waits:
            if not labels:
                if n == 1:
                    return False, fns[0]

                def blk(fr):
                    for f in fns:
                        f(fr)

                return False, blk

            def blk_goto(fr):
                i = 0
                while i < n:
                    try:
                        while i < n:
                            fns[i](fr)
                            i += 1
                    except _Goto as g:
                        if g.label.upper() not in labels:
                            raise
                        i = labels[g.label.upper()]
                        _tick(fr)

            return False, blk_goto

        def gblk(fr):
            run = fr.run
            i = 0
            while i < n:
                try:
                    while i < n:
                        if run.stepping:
                            if run.step_taken:
                                yield _SLICE_YIELD  # one statement per step in single-step
                            run.step_taken = True
                        run.line = lines[i]
                        if kinds[i]:
                            yield from fns[i](fr)
                        else:
                            fns[i](fr)
                        i += 1
                except _Goto as g:
                    if g.label.upper() not in labels:
                        raise
                    i = labels[g.label.upper()]
                    fr.rt.slice_left -= 1
                    if fr.rt.slice_left <= 0:
                        yield _slice_pred()

        # the same block as a plain call, for loops to run outside single-step mode (a
        # generator per iteration costs a busy loop more than its statements): statements
        # that cannot wait, and (fused, see compile_loops) generator statements that have a
        # plain form of their own (an IF of such blocks)
        plains = tuple(f if not w else getattr(f, "plain", None) for w, f in compiled)
        plain_ok = (all(p is not None for p in plains) if compile_loops.FUSE else not waits)
        if plain_ok and not labels:
            if n == 1:
                f0, line0 = plains[0], lines[0]

                def plain(fr):
                    fr.run.line = line0
                    f0(fr)
            else:
                pairs = tuple(zip(lines, plains, strict=True))

                def plain(fr):
                    run = fr.run
                    for line, f in pairs:
                        run.line = line
                        f(fr)

            gblk.plain = plain
            # (a loop's fused forms look at them; leaves: the statements that are plain calls
            # themselves, which set no line of their own)
            gblk.fns, gblk.lines = plains, lines
            gblk.leaves = tuple(not w for w, _ in compiled)
        return True, gblk

    def stmt(self, s, scope: _Scope):
        method = getattr(self, "s_" + type(s).__name__, None)
        if method is None:  # a statement the grammar knows and no compiler module handles yet
            return False, _raiser(_unsupported(f"the {type(s).__name__} statement", s.span))
        return method(s, scope)

    def s_Label(self, s, scope):
        return False, _noop

    def s_Assign(self, s: A.Assign, scope):
        value = s.value
        if isinstance(value, A.Name) and value.name.upper() not in scope.local_index and \
                value.name.upper() not in self.cp.cells and \
                self._user_routine(value.name) is not None:  # `v := f`: f without arguments
            value = A.Call(value.name, (), value.span)
        if isinstance(value, A.Call) and self._user_routine(value.name) is not None:
            call = self._call_gen(value.name, value.args, value.span, scope)
            setter = self.setter(s.target, scope)

            def assign_call(fr):
                result = yield from call(fr)
                setter(fr, result)

            return True, assign_call
        val, hoists = self.hoisted(lambda: self.expr(s.value, scope))
        setter = self.setter(s.target, scope)
        if hoists:
            def assign_hoisted(fr):
                yield from _run_hoists(fr, hoists)
                setter(fr, val(fr))

            return True, assign_hoisted

        def assign(fr):
            setter(fr, val(fr))

        return False, self._increment(s, scope, assign) or assign

    def _increment(self, s: A.Assign, scope, general):
        """``n := n + k`` / ``n := n - k`` (k an integer literal) on an INTEGER variable as
        one closure: a busy loop's counter, the commonest statement a polling program runs.
        Anything but an int in range (uninitialized, an overflow) takes ``general``, the
        statement compiled as usual, which reports it as always. None when not such a
        statement."""
        t, v = s.target, s.value
        if not (isinstance(t, A.Name) and isinstance(v, A.Binary) and v.op in ("+", "-")
                and isinstance(v.left, A.Name) and isinstance(v.right, A.IntLit)
                and v.left.name.upper() == t.name.upper()):
            return None
        key = t.name.upper()
        k = v.right.value if v.op == "+" else -v.right.value
        if key in scope.local_index:
            if scope.local_types.get(key) is None or scope.local_types[key].kind != "INTEGER":
                return None
            i = scope.local_index[key]

            def inc_local(fr):
                loc = fr.loc
                a = loc[i]
                if type(a) is int and INT_MIN <= a + k <= INT_MAX:
                    loc[i] = a + k
                else:
                    general(fr)

            def write_local(fr, v):
                fr.loc[i] = v

            # (what a loop's closed form needs: compile_loops._counters)
            inc_local.bulk = (("L", i), lambda fr: fr.loc[i], write_local, k)
            return inc_local
        cell = self.cp.cells.get(key)
        kind = getattr(self.cp.var_types.get(key), "kind", None)
        extra = getattr(self, "_consts_extra", None) or {}
        if cell is None or key in scope.consts or key in extra or kind != "INTEGER":
            return None

        def inc_global(fr):
            a = cell.v
            if type(a) is int and INT_MIN <= a + k <= INT_MAX:
                cell.v = a + k
            else:
                general(fr)

        def write_global(fr, v):
            cell.v = v

        inc_global.bulk = (("G", key), lambda fr: cell.v, write_global, k)
        return inc_global

    def s_CallStmt(self, s: A.CallStmt, scope):
        (waits, fn), hoists = self.hoisted(lambda: self._call_stmt(s, scope))
        if not hoists:
            return waits, fn
        gfn = _as_gen(waits, fn)

        def call_hoisted(fr):  # arguments call user functions that may wait: those first
            yield from _run_hoists(fr, hoists)
            yield from gfn(fr)

        return True, call_hoisted

    def _call_stmt(self, s: A.CallStmt, scope):
        info = self._user_routine(s.name)
        if info is not None:
            call = self._call_gen(s.name, s.args, s.span, scope)
            if self.in_action:
                return False, lambda fr: fr.run.interrupt(_drain(call(fr)))
            return True, lambda fr: _drain(call(fr))
        if s.name.upper() in DEVICE_CALLS:
            waits, fn = self.device_call(s, scope)
            if waits and self.in_action:  # a condition action must not wait: run it through
                return False, _sync_actions(fn, s.span)
            return waits, fn
        fn = self.builtin_call(s.name, s.args, s.span, scope, statement=True)
        return False, fn

    def s_If(self, s: A.If, scope):
        cond, hoists = self.hoisted(lambda: self.cond(s.cond, scope, "IF"))
        tw, tfn = self.block(s.then, scope)
        ew, efn = self.block(s.orelse, scope)
        if hoists:  # the condition calls user functions that may wait
            ctg, ceg = _as_gen(tw, tfn), _as_gen(ew, efn)

            def if_hoisted(fr):
                yield from _run_hoists(fr, hoists)
                if cond(fr):
                    yield from ctg(fr)
                else:
                    yield from ceg(fr)

            return True, if_hoisted
        if not (tw or ew):
            return False, lambda fr: tfn(fr) if cond(fr) else efn(fr)
        tg, eg = _as_gen(tw, tfn), _as_gen(ew, efn)

        def if_gen(fr):
            if cond(fr):
                yield from tg(fr)
            else:
                yield from eg(fr)

        tp, ep = getattr(tg, "plain", None), getattr(eg, "plain", None)
        if tp is not None and ep is not None:  # both branches plain: the IF is too
            if not s.orelse:
                if_gen.plain = lambda fr: tp(fr) if cond(fr) else None
            else:
                if_gen.plain = lambda fr: tp(fr) if cond(fr) else ep(fr)
        return True, if_gen

    def s_Select(self, s: A.Select, scope):
        sel, hoists = self.hoisted(lambda: self.expr(s.expr, scope))
        cases = []
        for c in s.cases:
            vals = [self.expr(v, scope) for v in c.values]
            w, fn = self.block(c.body, scope)
            cases.append((vals, _as_gen(w, fn)))
        ow, ofn = self.block(s.orelse or (), scope)
        orelse = _as_gen(ow, ofn)
        has_else = s.orelse is not None
        span = s.span

        def select(fr):
            if hoists:
                yield from _run_hoists(fr, hoists)
            v = sel(fr)
            for vals, body in cases:
                for f in vals:
                    if f(fr) == v:
                        yield from body(fr)
                        return
            if not has_else:
                raise _err(f"no CASE matches the value {format_value(v)} of SELECT", span)
            yield from orelse(fr)

        return True, select

    def s_Goto(self, s: A.Goto, scope):
        label, span = s.label, s.span

        def goto(fr):
            raise _Goto(label, span)

        return False, goto

    def s_Return(self, s: A.Return, scope):
        val, hoists = self.hoisted(lambda: self.expr(s.value, scope)) if s.value is not None \
            else (None, ())
        if hoists:
            def ret_hoisted(fr):
                yield from _run_hoists(fr, hoists)
                raise _Return(val(fr))

            return True, ret_hoisted

        def ret(fr):
            raise _Return(val(fr) if val is not None else None)

        return False, ret

    def s_ExitCycle(self, s, scope):
        def exit_cycle(fr):
            raise _ExitCycle()

        return False, exit_cycle

    def s_Delay(self, s: A.Delay, scope):
        ms = self.expr(s.ms, scope)
        span = s.span

        def delay(fr):
            d = ms(fr)
            if type(d) not in (int, float) or d < 0:
                raise _err(f"DELAY needs a non-negative number of ms, not {format_value(d)}", span)
            rt = fr.rt
            end = rt.now + d / 1000.0 - 1e-9
            if rt.now < end:
                yield _waking(lambda: rt.now >= end, end)

        return True, delay

    def s_WaitFor(self, s: A.WaitFor, scope):
        cond = self.cond(s.cond, scope, "WAIT FOR")
        if _reads_only_inputs(s.cond, scope, self):
            # changes only when an input or a variable does: wakes on the outside world
            def wait_for(fr):
                if not cond(fr):
                    yield _waking(lambda: cond(fr), EXTERNAL)
        else:
            def wait_for(fr):
                if not cond(fr):
                    yield lambda: cond(fr)

        return True, wait_for

    def s_SemStmt(self, s: A.SemStmt, scope):
        get = self.expr(s.sem, scope)
        span, op = s.span, s.op

        def sem_of(fr) -> Semaphore:
            v = get(fr)
            if not isinstance(v, Semaphore):
                raise _err(f"{op} needs a SEMAPHORE, not {type_name(v)}", span)
            return v

        if op is A.SemOp.WAIT:
            def wait(fr):
                sem = sem_of(fr)
                while sem.count <= 0:
                    yield _waking(lambda: sem.count > 0, EXTERNAL)
                sem.count -= 1

            return True, wait
        if op is A.SemOp.SIGNAL:
            def signal(fr):
                sem_of(fr).count += 1

            return False, signal

        def cancel(fr):
            sem_of(fr).count = 0

        return False, cancel

    def s_Pulse(self, s: A.Pulse, scope):
        port, index = self._port_target(s.target, scope, s.span)
        ms = self.expr(s.ms, scope)
        span = s.span

        def pulse(fr):
            fr.rt.pulse(port, _int_of(index(fr), span), float(ms(fr)))

        return False, pulse

    def _port_target(self, e, scope, span):
        if (isinstance(e, A.Index) and isinstance(e.base, A.SysVar) and e.base.name in PORTS
                and len(e.indices) == 1):
            return e.base.name, self.expr(e.indices[0], scope)
        raise PdlRuntimeError("PULSE needs an output port such as $DOUT[n]", span)

    def s_ProgStmt(self, s: A.ProgStmt, scope):
        progs, op, span = s.progs, s.op, s.span
        me = self.cp.name

        def prog_stmt(fr):
            rt = fr.rt
            names = progs or (me,)
            for p in names:
                if op is A.ProgOp.ACTIVATE:
                    rt.activate(p, span)
                elif op is A.ProgOp.DEACTIVATE:
                    rt.deactivate(p)
                else:
                    rt.set_paused(p, op is A.ProgOp.PAUSE)

        if op is A.ProgOp.PAUSE and not progs:
            def pause_self(fr):
                fr.run.paused = True
                yield _slice_pred()

            return True, pause_self
        if op is A.ProgOp.DEACTIVATE and not progs:
            def stop_self(fr):
                raise _Return(None)

            return False, stop_self
        return False, prog_stmt

    def s_CycleMark(self, s, scope):
        return False, _noop

    def _is_variable(self, a, scope) -> bool:
        """True when ``a`` designates a variable (constants and ports are passed by value)."""
        while isinstance(a, A.Index | A.Field):
            a = a.base
        if isinstance(a, A.Name):
            key = a.name.upper()
            return key in scope.local_index or key in self.cp.cells
        return isinstance(a, A.SysVar) and a.name in SYSVARS and not SYSVARS[a.name].read_only

    def _user_routine(self, name: str) -> RoutineInfo | None:
        return self.cp.routines.get(name.upper())

    def _call_gen(self, name: str, args, span: Span, scope):
        key = name.upper()
        info = self.cp.routines[key]
        argfns = []
        writeback = []
        for i, a in enumerate(args):
            if _is_designator(a) and self._is_variable(a, scope):
                # by reference: an uninitialized variable may be passed for the routine to set
                # (real servers parse into such variables); reading it there is the error
                argfns.append(self.expr_raw(a, scope))
                writeback.append((i, self.setter(a, scope)))
            else:
                argfns.append(self.expr(a, scope))
        rt = self.rt
        nparams = len(info.node.params)
        nargs = len(args)

        local_info = info

        def call(fr):
            info = local_info
            if info.body is None:  # declared EXPORTED FROM another program: its body there
                info = _exported_routine(fr.rt, local_info, key)
                if info is None:
                    raise _unsupported(f"routine {name} (declared EXPORTED FROM "
                                       f"{local_info.node.exported_from}, not loaded)", span)
            if nargs != nparams:
                raise _err(f"{name} takes {nparams} arguments, {nargs} given", span)
            new = Frame(fr.run, info.nloc)
            loc = new.loc
            for i, f in enumerate(argfns):
                v = f(fr)
                loc[i] = v if v is UNINIT else info.ptypes[i].coerce(v, span)
            _init_locals(info, loc)
            result = None
            try:
                yield from info.body(new)
            except _Return as r:
                result = r.value
            except PdlRuntimeError as exc:
                exc.stack = (StackFrame(name, span), *exc.stack)
                raise
            except RecursionError:
                raise _err(f"recursion too deep in {name}", span) from None
            for i, setter in writeback:
                if loc[i] is not UNINIT:
                    setter(fr, loc[i])
            if info.is_func:
                if result is None:
                    raise _err(f"function {name} ended without RETURN(value)", span)
                result = info.local_types["$RESULT"].coerce(result, span)
            return result

        del rt
        return call


def _exported_routine(rt, info, key: str):
    """The routine with a body that a ``ROUTINE r ... EXPORTED FROM prog`` declaration names:
    ``prog``'s own (once ``prog`` is loaded), or None."""
    owner = (info.node.exported_from or "").upper()
    prog = rt.compiled.get(owner)
    target = prog.routines.get(key) if prog is not None else None
    return target if target is not None and target.body is not None else None


_STATIC = (A.IntLit, A.RealLit, A.StrLit)


def _reads_only_inputs(e, scope, compiler) -> bool:
    """True when expression ``e`` reads nothing but literals, constants, variables and I/O
    ports (``$DIN[i]``, ...): no function, no clock ($TIMER), no arm state. Such a WAIT FOR
    can only turn true when an input or a variable changes (``Runtime.quiet_until``)."""
    if isinstance(e, _STATIC):
        return True
    if isinstance(e, A.Paren):
        return _reads_only_inputs(e.expr, scope, compiler)
    if isinstance(e, A.Unary):
        return _reads_only_inputs(e.operand, scope, compiler)
    if isinstance(e, A.Binary):
        return (_reads_only_inputs(e.left, scope, compiler)
                and _reads_only_inputs(e.right, scope, compiler))
    if isinstance(e, A.Index):
        base = e.base
        ok_base = ((isinstance(base, A.SysVar) and base.name.upper() in PORTS)
                   or _reads_only_inputs(base, scope, compiler))
        return ok_base and all(_reads_only_inputs(i, scope, compiler) for i in e.indices)
    if isinstance(e, A.Field):
        return _reads_only_inputs(e.base, scope, compiler)
    if isinstance(e, A.Name):
        key = e.name.upper()
        return (key in scope.local_index or key in scope.consts or key in compiler.cp.cells
                or key in compiler.cp.consts or key in CONSTANTS) and \
            key not in compiler.cp.routines
    return False  # calls, system variables, anything new: polled every tick
