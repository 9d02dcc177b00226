"""AST -> Python closures for the stepped runtime (see :mod:`interpreter.runtime`).

Expressions compile to ``f(frame) -> value``. A statement compiles to ``(waits, fn)``: when
``waits`` is False, ``fn(frame)`` runs it; otherwise ``fn(frame)`` is a generator that yields
wait predicates. Control transfer uses exceptions (GOTO, RETURN, EXIT CYCLE), caught by the
block that owns the label, the routine call and the cycle loop respectively.
"""

from __future__ import annotations

import math

from vrc.interpreter import ast as A
from vrc.interpreter.builtins import BUILTINS, BuiltinError, BuiltinUnsupported
from vrc.interpreter.errors import Frame as StackFrame
from vrc.interpreter.errors import PdlRuntimeError, PdlUnsupportedError, Span
from vrc.interpreter.names import NameKind, is_predefined
from vrc.interpreter.ports import (
    ConditionHook,
    HandAction,
    Interpolation,
    MotionEvent,
    MotionRejected,
    MotionState,
    MotionVars,
    MoveRequest,
    MoveTarget,
)
from vrc.interpreter.sysvars import CONSTANTS, ENUM_NAME, LUN_CRT, LUN_TP, PORTS, SYSVARS, TIMER
from vrc.interpreter.values import (
    UNINIT,
    JointPos,
    PdlArray,
    PdlPath,
    PdlRecord,
    Position,
    Semaphore,
    Vector,
    copy_value,
    format_value,
)

INT_MIN, INT_MAX = -(2**31), 2**31 - 1


class Cell:
    """Storage of one program-level variable (shared by programs through EXPORTED FROM)."""

    __slots__ = ("name", "v")

    def __init__(self, name: str, v=UNINIT):
        self.name = name
        self.v = v


class Frame:
    """Activation record: routine locals ``loc`` and the program run it belongs to."""

    __slots__ = ("loc", "rt", "run")

    def __init__(self, run, nloc: int):
        self.run = run
        self.rt = run.rt
        self.loc = [UNINIT] * nloc


class _Goto(Exception):
    def __init__(self, label: str, span: Span):
        self.label = label
        self.span = span


class _Return(Exception):
    def __init__(self, value):
        self.value = value


class _ExitCycle(Exception):
    pass


def _err(msg: str, span: Span) -> PdlRuntimeError:
    return PdlRuntimeError(msg, span)


def _unsupported(what: str, span: Span) -> PdlUnsupportedError:
    return PdlUnsupportedError(f"not supported in vrc: {what}", span)


# ====================================================================== types / coercion


class _Type:
    """Compiled declared type: builds default values and checks/coerces assigned values."""

    __slots__ = ("dims", "elem", "fields", "kind", "rec", "size")

    def __init__(self, kind, size=None, dims=None, elem=None, rec=None, fields=None):
        self.kind, self.size, self.dims, self.elem = kind, size, dims, elem
        self.rec, self.fields = rec, fields

    def initial(self):
        if self.kind == "ARRAY":
            n = math.prod(self.dims)
            return PdlArray(self.dims, [self.elem.initial() for _ in range(n)])
        if self.kind == "RECORD":
            return PdlRecord(self.rec, {k: t.initial() for k, t in self.fields.items()})
        if self.kind == "SEMAPHORE":
            return Semaphore()
        if self.kind == "PATH":
            return PdlPath(self.rec)
        return UNINIT

    def coerce(self, v, span: Span):
        k = self.kind
        t = type(v)
        if k == "INTEGER":
            if t is int:
                return v
        elif k == "REAL":
            if t is float:
                return v
            if t is int:
                return float(v)
        elif k == "BOOLEAN":
            if t is bool:
                return v
        elif k == "STRING":
            if t is str:
                if self.size is not None and len(v) > self.size:
                    raise _err(f"string of length {len(v)} does not fit in STRING[{self.size}]",
                               span)
                return v
        elif k == "POSITION":
            if t is Position:
                return v
        elif k == "JOINTPOS":
            if t is JointPos:
                return v
        elif k == "VECTOR":
            if t is Vector:
                return v
        elif k == "ARRAY":
            if t is PdlArray and v.dims == self.dims:
                return v.copy()
        elif k == "RECORD":
            if t is PdlRecord and v.type_name == self.rec:
                return v.copy()
        elif k in ("ANY", "XTNDPOS", "SEMAPHORE", "PATH"):
            return copy_value(v)
        if v is UNINIT:
            raise _err("uninitialized value", span)
        raise _err(f"cannot assign {type_name(v)} to {self.kind}", span)


def type_name(v) -> str:
    """The PDL2 type name of a run-time value."""
    if isinstance(v, bool):
        return "BOOLEAN"
    return {int: "INTEGER", float: "REAL", str: "STRING", Position: "POSITION",
            JointPos: "JOINTPOS", Vector: "VECTOR", PdlArray: "ARRAY", PdlRecord: "RECORD",
            Semaphore: "SEMAPHORE", PdlPath: "PATH"}.get(type(v), "UNKNOWN")


ANY = _Type("ANY")


# ====================================================================== program compilation


class RoutineInfo:
    __slots__ = (
        "body",
        "consts",
        "is_func",
        "local_index",
        "local_types",
        "nloc",
        "node",
        "params",
        "ptypes",
        "waits",
    )

    def __init__(self, node: A.Routine):
        self.node = node
        self.body = None
        self.waits = True
        self.is_func = node.ret is not None


class CompiledProgram:
    """A program compiled against one Runtime."""

    def __init__(self, node: A.Program, rt):
        self.node = node
        self.name = node.name
        self.rt = rt
        self.consts: dict[str, object] = {}
        self.types: dict[str, A.RecordDecl] = {}
        self.cells: dict[str, Cell] = {}
        self.var_types: dict[str, _Type] = {}
        self.routines: dict[str, RoutineInfo] = {}
        self.main = None

    def new_top_frame(self, run) -> Frame:
        return Frame(run, 0)


def compile_program(node: A.Program, rt) -> CompiledProgram:
    """Compile a parsed program for ``rt`` (a :class:`~interpreter.runtime.Runtime`)."""
    cp = CompiledProgram(node, rt)
    c = _Compiler(cp, rt)
    c.program()
    return cp


class _Scope:
    """Name resolution inside a routine (locals) or the main body (no locals)."""

    def __init__(self, routine: RoutineInfo | None):
        self.routine = routine
        self.local_index = routine.local_index if routine else {}
        self.local_types = routine.local_types if routine else {}
        self.consts = routine.consts if routine else {}


class _Compiler:
    def __init__(self, cp: CompiledProgram, rt):
        self.cp = cp
        self.rt = rt
        self.in_action = False

    # ------------------------------------------------------------ declarations
    def const_value(self, e: A.Expr, consts: dict):
        fn = self.expr(e, _Scope(None), consts_extra=consts)

        class _F:  # a frame is not needed for constant expressions
            loc = ()
            run = None
            rt = self.rt

        return fn(_F)

    def type_of(self, t: A.TypeRef, consts: dict) -> _Type:
        if isinstance(t, A.ArrayType):
            dims = tuple(int(self.const_value(d, consts)) for d in t.dims)
            return _Type("ARRAY", dims=dims, elem=self.type_of(t.elem, consts))
        if isinstance(t, A.PathType):
            return _Type("PATH", rec=t.node.upper())
        name = t.name
        if name in ("INTEGER", "REAL", "BOOLEAN", "POSITION", "JOINTPOS", "VECTOR", "SEMAPHORE",
                    "XTNDPOS"):
            return _Type(name)
        if name == "STRING":
            size = int(self.const_value(t.size, consts)) if t.size is not None else None
            return _Type("STRING", size=size)
        rec = self.cp.types.get(name)
        if rec is None:
            return ANY
        fields = {}
        for f in rec.fields:
            fields[f.name.upper()] = self.type_of(f.type, consts) if f.type is not None else ANY
        return _Type("RECORD", rec=name, fields=fields)

    def program(self) -> None:
        cp, node, rt = self.cp, self.cp.node, self.rt
        for c in node.consts:
            cp.consts[c.name.upper()] = self.const_value(c.value, cp.consts)
        for t in node.types:
            cp.types[t.name.upper()] = t
        for v in node.vars:
            key = v.name.upper()
            vt = self.type_of(v.type, cp.consts)
            owner = (v.exported_from or node.name).upper()
            shared_key = (owner, key)
            if v.exported_from is not None or v.is_global:
                cell = rt.exported.get(shared_key)
                if cell is None:
                    cell = rt.exported[shared_key] = Cell(key, vt.initial())
            else:
                cell = Cell(key, vt.initial())
            if v.init is not None and cell.v is UNINIT:
                cell.v = vt.coerce(self.const_value(v.init, cp.consts), v.span)
            cp.cells[key] = cell
            cp.var_types[key] = vt
        for r in node.routines:
            key = r.name.upper()
            info = cp.routines.get(key)
            if info is None or r.body is not None:
                info = RoutineInfo(r)
                info.consts = {}
                for c in r.consts:
                    info.consts[c.name.upper()] = self.const_value(c.value, {**cp.consts,
                                                                          **info.consts})
                info.params = [p.name.upper() for p in r.params]
                info.ptypes = [self.type_of(p.type, cp.consts) for p in r.params]
                info.local_index = {n: i for i, n in enumerate(info.params)}
                info.local_types = dict(zip(info.params, info.ptypes, strict=True))
                for v in r.vars:
                    info.local_index.setdefault(v.name.upper(), len(info.local_index))
                    info.local_types[v.name.upper()] = self.type_of(v.type, {**cp.consts,
                                                                            **info.consts})
                if r.ret is not None:
                    info.local_types["$RESULT"] = self.type_of(r.ret, cp.consts)
                info.nloc = len(info.local_index)
                cp.routines[key] = info
        for info in cp.routines.values():
            if info.node.body is not None:
                scope = _Scope(info)
                waits, body = self.block(info.node.body, scope)
                info.body = _as_gen(waits, body)
        cp.main = self.main_body(node)

    def main_body(self, node: A.Program):
        scope = _Scope(None)
        body = list(node.body)
        cut = next((i for i, s in enumerate(body) if isinstance(s, A.CycleMark)), None)
        if node.begin_cycle:
            init, loop = [], body
        elif cut is not None:
            init, loop = body[:cut], body[cut + 1 :]
        else:
            init, loop = body, None
        iw, ifn = self.block(tuple(init), scope)
        init_gen = _as_gen(iw, ifn)
        loop_gen = None
        if loop is not None:
            lw, lfn = self.block(tuple(loop), scope)
            loop_gen = _as_gen(lw, lfn)

        program_name = node.name

        def main(fr):
            try:
                yield from init_gen(fr)
                if loop_gen is not None:
                    while True:
                        hook = fr.rt.on_cycle
                        if hook is not None:  # a CYCLE iteration starts (control unit's clock)
                            hook(program_name)
                        try:
                            yield from loop_gen(fr)
                        except _ExitCycle:  # ends this iteration only
                            continue
                        fr.rt.slice_left -= 1
                        if fr.rt.slice_left <= 0:
                            yield _slice_pred()
            except _Return:
                return
            except _ExitCycle:
                return

        return main

    # ------------------------------------------------------------ blocks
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

        return True, gblk

    # ------------------------------------------------------------ statements
    def stmt(self, s, scope: _Scope):
        method = getattr(self, "s_" + type(s).__name__)
        return method(s, scope)

    def s_Label(self, s, scope):
        return False, _noop

    def s_Assign(self, s: A.Assign, scope):
        if isinstance(s.value, A.Call) and self._user_routine(s.value.name) is not None:
            call = self._call_gen(s.value.name, s.value.args, s.value.span, scope)
            setter = self.setter(s.target, scope)

            def assign_call(fr):
                result = yield from call(fr)
                setter(fr, result)

            return True, assign_call
        val = self.expr(s.value, scope)
        setter = self.setter(s.target, scope)
        return False, lambda fr: setter(fr, val(fr))

    def s_CallStmt(self, s: A.CallStmt, scope):
        info = self._user_routine(s.name)
        if info is not None:
            call = self._call_gen(s.name, s.args, s.span, scope)
            if self.in_action:
                return False, lambda fr: fr.run.interrupt(_drain(call(fr)))
            return True, lambda fr: _drain(call(fr))
        fn = self.builtin_call(s.name, s.args, s.span, scope, statement=True)
        return False, fn

    def s_If(self, s: A.If, scope):
        cond = self.cond(s.cond, scope, "IF")
        tw, tfn = self.block(s.then, scope)
        ew, efn = self.block(s.orelse, scope)
        if not (tw or ew):
            return False, lambda fr: tfn(fr) if cond(fr) else efn(fr)
        tg, eg = _as_gen(tw, tfn), _as_gen(ew, efn)

        def if_gen(fr):
            if cond(fr):
                yield from tg(fr)
            else:
                yield from eg(fr)

        return True, if_gen

    def s_Select(self, s: A.Select, scope):
        sel = self.expr(s.expr, scope)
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

    def s_For(self, s: A.For, scope):
        start, stop = self.expr(s.start, scope), self.expr(s.stop, scope)
        get = self.expr(A.Name(s.var, s.var_span), scope)
        setv = self.setter(A.Name(s.var, s.var_span), scope)
        w, body = self.block(s.body, scope)
        step = -1 if s.down else 1
        span = s.span
        gbody = _as_gen(w, body)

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
                    yield _slice_pred()

        return True, for_gen

    def s_While(self, s: A.While, scope):
        cond = self.cond(s.cond, scope, "WHILE")
        w, body = self.block(s.body, scope)
        if not w:
            def while_fast(fr):
                rt = fr.rt
                while cond(fr):
                    body(fr)
                    rt.slice_left -= 1
                    if rt.slice_left <= 0:
                        yield _slice_pred()

            return True, while_fast
        gbody = _as_gen(w, body)

        def while_gen(fr):
            rt = fr.rt
            while cond(fr):
                yield from gbody(fr)
                rt.slice_left -= 1
                if rt.slice_left <= 0:
                    yield _slice_pred()

        return True, while_gen

    def s_Repeat(self, s: A.Repeat, scope):
        cond = self.cond(s.cond, scope, "UNTIL")
        w, body = self.block(s.body, scope)
        gbody = _as_gen(w, body)

        def repeat(fr):
            rt = fr.rt
            while True:
                yield from gbody(fr)
                if cond(fr):
                    return
                rt.slice_left -= 1
                if rt.slice_left <= 0:
                    yield _slice_pred()

        return True, repeat

    def s_Goto(self, s: A.Goto, scope):
        label, span = s.label, s.span

        def goto(fr):
            raise _Goto(label, span)

        return False, goto

    def s_Return(self, s: A.Return, scope):
        val = self.expr(s.value, scope) if s.value is not None else None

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
                yield lambda: rt.now >= end

        return True, delay

    def s_WaitFor(self, s: A.WaitFor, scope):
        cond = self.cond(s.cond, scope, "WAIT FOR")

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
                    yield lambda: sem.count > 0
                sem.count -= 1

            return True, wait
        if op is A.SemOp.SIGNAL:
            def signal(fr):
                sem_of(fr).count += 1

            return False, signal

        def cancel(fr):
            sem_of(fr).count = 0

        return False, cancel

    def s_Write(self, s: A.Write, scope):
        lun = self.expr(s.lun, scope)
        items = []
        for it in s.items:
            if isinstance(it.expr, A.Name) and it.expr.name.upper() == "NL":
                items.append((None, None, None))
                continue
            items.append((self.expr(it.expr, scope),
                          self.expr(it.width, scope) if it.width is not None else None,
                          self.expr(it.prec, scope) if it.prec is not None else None))
        span = s.span

        def write(fr):
            out = []
            for val, width, prec in items:
                if val is None:
                    out.append("\n")
                    continue
                v = val(fr)
                if width is None:
                    out.append(format_value(v))
                    continue
                w = _int_of(width(fr), span)
                if prec is not None and isinstance(v, int | float) and not isinstance(v, bool):
                    out.append(f"{float(v):{w}.{_int_of(prec(fr), span)}f}")
                else:
                    out.append(f"{format_value(v):>{w}}")
            unit = lun(fr)
            if unit not in (LUN_CRT, LUN_TP):
                raise _unsupported(f"WRITE to logical unit {format_value(unit)}", span)
            fr.rt.write(unit, "".join(out))

        return False, write

    def s_Read(self, s, scope):
        return False, _raiser(_unsupported("READ", s.span))

    def s_OpenFile(self, s, scope):
        return False, _raiser(_unsupported("OPEN FILE", s.span))

    def s_CloseFile(self, s, scope):
        return False, _raiser(_unsupported("CLOSE FILE", s.span))

    def s_Hand(self, s: A.Hand, scope):
        hand = self.expr(s.hand, scope)
        arm = self.expr(s.arm, scope) if s.arm is not None else None
        action = HandAction(s.op.value)
        span = s.span

        def hand_stmt(fr):
            rt = fr.rt
            n = _int_of(hand(fr), span)
            a = _int_of(arm(fr), span) if arm is not None else rt.sysvars["$PROG_ARM"]
            aid = rt.arm.hand(a, n, action)
            if not rt.arm.hand_done(aid):
                yield lambda: rt.arm.hand_done(aid)

        return True, hand_stmt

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

    def s_ConditionDef(self, s: A.ConditionDef, scope):
        number = self.expr(s.number, scope)
        saved, self.in_action = self.in_action, True
        whens = []
        edges: list = []
        self._edges = edges
        for w in s.whens:
            ev = self.expr(w.expr, scope) if w.expr is not None else None
            action_waits, actions = self.block(w.actions, scope)
            if action_waits:  # loops compile to generators: run them through at once
                actions = _sync_actions(actions, w.span)
            whens.append((w.kind, ev, actions, w.span))
        self.in_action = saved
        self._edges = None
        nodisable, span = s.nodisable, s.span
        has_other = any(k is A.EventKind.OTHER for k, *_ in whens)

        from vrc.interpreter.runtime import CondState

        def define(fr):
            n = _int_of(number(fr), span)
            fr.run.conditions[n] = CondState(n, nodisable, whens, fr, edges)
            fr.run.conditions[n].has_other = has_other
            fr.run.conditions[n].span = span

        return False, define

    def s_CondStmt(self, s: A.CondStmt, scope):
        numbers = [self.expr(n, scope) for n in s.numbers]
        span, op = s.span, s.op

        def cond_stmt(fr):
            for f in numbers:
                n = _int_of(f(fr), span)
                cond = fr.run.conditions.get(n)
                if cond is None:
                    raise _err(f"CONDITION[{n}] is not defined", span)
                if op is A.CondOp.ENABLE:
                    _enable(cond, span)
                elif op is A.CondOp.DISABLE:
                    cond.enabled = False
                else:
                    del fr.run.conditions[n]

        return False, cond_stmt

    def s_ArmStmt(self, s: A.ArmStmt, scope):
        arms = [self.expr(a, scope) for a in s.arms]
        op, span = s.op, s.span
        if op in (A.ArmOp.DETACH, A.ArmOp.ATTACH):
            return False, _raiser(_unsupported(op.value, span))

        def arm_stmt(fr):
            rt = fr.rt
            nums = [_int_of(a(fr), span) for a in arms] or [rt.sysvars["$PROG_ARM"]]
            for n in nums:
                if op is A.ArmOp.CANCEL_ALL:
                    rt.arm.cancel(n, True)
                elif op is A.ArmOp.CANCEL_CURRENT:
                    rt.arm.cancel(n, False)
                elif op is A.ArmOp.LOCK:
                    rt.arm.lock(n, True)
                elif op is A.ArmOp.UNLOCK:
                    rt.arm.lock(n, False)
                elif op is A.ArmOp.RESUME:
                    rt.arm.resume(n)
                elif op is A.ArmOp.HOLD:
                    rt.arm.hold(n)

        return False, arm_stmt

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

    def s_Move(self, s: A.Move, scope):
        target = self.expr(s.target, scope)
        via = self.expr(s.via, scope) if s.via is not None else None
        by = self.expr(s.by, scope) if s.by is not None else None
        arm = self.expr(s.arm, scope) if s.arm is not None else None
        withs = []
        conds = []
        for w in s.withs:
            if isinstance(w, A.WithCond):
                conds.append(self.expr(w.number, scope))
            else:
                name = w.target.name if isinstance(w.target, A.SysVar) else None
                withs.append((name, self.expr(w.value, scope), w.span))
        span, advance = s.span, s.advance
        kind = MoveTarget(s.kind.value)
        interp_kw = s.interp
        prog = self.cp.name

        def move(fr):
            rt = fr.rt
            sv = dict(rt.sysvars)
            for name, val, wspan in withs:
                if name is None or name not in SYSVARS:
                    raise _unsupported(f"WITH {name or 'this variable'}", wspan)
                sv[name] = _check_sysvar(name, val(fr), wspan)
            tgt = target(fr)
            if kind in (MoveTarget.TO, MoveTarget.NEAR):
                if not isinstance(tgt, Position | JointPos):
                    raise _err(f"MOVE destination must be a POSITION or JOINTPOS, not "
                               f"{type_name(tgt)}", span)
            elif kind is MoveTarget.AWAY:
                tgt = float(_num_of(tgt, span))
            elif kind is MoveTarget.RELATIVE:
                if not isinstance(tgt, Vector):
                    raise _err("MOVE RELATIVE needs a VECTOR", span)
            elif kind is MoveTarget.ALONG:
                if not isinstance(tgt, PdlPath):
                    raise _err("MOVE ALONG needs a PATH", span)
                tgt = tuple(tgt.nodes)
            interp = Interpolation(interp_kw) if interp_kw else Interpolation(
                ENUM_NAME[("MOVE_TYPE", sv["$MOVE_TYPE"])])
            hooks = []
            cond_states = []
            for cf in conds:
                n = _int_of(cf(fr), span)
                cond = fr.run.conditions.get(n)
                if cond is None:
                    raise _err(f"CONDITION[{n}] is not defined", span)
                cond_states.append(cond)
                for kind_, ev, _a, _s in cond.whens:
                    if kind_ in _MOTION_EVENTS:
                        value = float(ev(fr)) if ev is not None else 0.0
                        hooks.append(ConditionHook(n, MotionEvent(kind_.value), value))
            req = MoveRequest(
                arm=_int_of(arm(fr), span) if arm is not None else rt.sysvars["$PROG_ARM"],
                interpolation=interp, kind=kind, target=tgt,
                via=via(fr) if via is not None else None,
                by=float(_num_of(by(fr), span)) if by is not None else None,
                frame=s.frame, fly=s.fly, advance=advance, vars=_snapshot(sv),
                conditions=tuple(hooks), program=prog, span=span,
            )
            try:
                mid = rt.arm.submit(req)
            except MotionRejected as exc:
                raise _err(f"unreachable position: {exc.reason}", span) from None
            for cond in cond_states:
                cond.motion_id = mid
                cond.motion_start = False
                _enable(cond, span)
            if advance:
                return
            state = rt.arm.progress(mid).state
            if state in (MotionState.PENDING, MotionState.RUNNING):
                yield lambda: rt.arm.progress(mid).state not in (MotionState.PENDING,
                                                                 MotionState.RUNNING)
            prog_ = rt.arm.progress(mid)
            if prog_.state is MotionState.FAILED:
                raise _err(f"unreachable position: {prog_.error or 'motion failed'}", span)

        return True, move

    def s_CycleMark(self, s, scope):
        return False, _noop

    # ------------------------------------------------------------ routines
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
            argfns.append(self.expr(a, scope))
            if _is_designator(a) and self._is_variable(a, scope):
                writeback.append((i, self.setter(a, scope)))
        rt = self.rt
        nparams = len(info.node.params)
        nargs = len(args)

        def call(fr):
            if info.body is None:
                raise _unsupported(f"routine {name} (declared EXPORTED FROM "
                                   f"{info.node.exported_from}, not loaded)", span)
            if nargs != nparams:
                raise _err(f"{name} takes {nparams} arguments, {nargs} given", span)
            new = Frame(fr.run, info.nloc)
            loc = new.loc
            for i, f in enumerate(argfns):
                loc[i] = info.ptypes[i].coerce(f(fr), span)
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
                setter(fr, loc[i])
            if info.is_func:
                if result is None:
                    raise _err(f"function {name} ended without RETURN(value)", span)
                result = info.local_types["$RESULT"].coerce(result, span)
            return result

        del rt
        return call

    # ------------------------------------------------------------ conditions / exprs
    def cond(self, e, scope, what: str):
        f = self.expr(e, scope)
        span = e.span

        def c(fr):
            v = f(fr)
            if v is True or v is False:
                return v
            raise _err(f"{what} condition must be BOOLEAN, not {type_name(v)}", span)

        return c

    def expr(self, e, scope: _Scope, consts_extra: dict | None = None):
        method = getattr(self, "e_" + type(e).__name__)
        if consts_extra is not None:
            saved = getattr(self, "_consts_extra", None)
            self._consts_extra = consts_extra
            try:
                return method(e, scope)
            finally:
                self._consts_extra = saved
        return method(e, scope)

    def e_IntLit(self, e, scope):
        v = e.value
        if v > INT_MAX:
            return _raiser(_err(f"integer {v} does not fit in 32 bits", e.span))
        return lambda fr: v

    def e_RealLit(self, e, scope):
        v = e.value
        return lambda fr: v

    def e_StrLit(self, e, scope):
        v = e.value
        return lambda fr: v

    def e_Paren(self, e, scope):
        return self.expr(e.expr, scope)

    def e_JntLit(self, e, scope):
        items = [self.expr(i, scope) for i in e.items]
        span = e.span
        return lambda fr: JointPos(tuple(float(_num_of(f(fr), span)) for f in items))

    def e_Name(self, e: A.Name, scope):
        key = e.name.upper()
        span = e.span
        if key in scope.local_index:
            i = scope.local_index[key]

            def local(fr):
                v = fr.loc[i]
                if v is UNINIT:
                    raise _err(f"variable {e.name} is uninitialized", span)
                return v

            return local
        extra = getattr(self, "_consts_extra", None) or {}
        if key in scope.consts:
            v = scope.consts[key]
            return lambda fr: v
        if key in extra:
            v = extra[key]
            return lambda fr: v
        cell = self.cp.cells.get(key)
        if cell is not None:
            def glob(fr):
                v = cell.v
                if v is UNINIT:
                    raise _err(f"variable {e.name} is uninitialized", span)
                return v

            return glob
        if key in self.cp.consts:
            v = self.cp.consts[key]
            return lambda fr: v
        if key in CONSTANTS:
            v = CONSTANTS[key][1]
            return lambda fr: v
        info = self.cp.routines.get(key)
        if info is not None:
            call = self._call_gen(e.name, (), span, scope)
            return lambda fr: _run_sync(call(fr), e.name, span)
        if key in BUILTINS:
            return self.builtin_call(e.name, (), span, scope)
        if is_predefined(key, NameKind.CONSTANT) or is_predefined(key, NameKind.BUILTIN):
            return _raiser(_unsupported(f"predefined name {e.name}", span))
        return _raiser(_err(f"undeclared name {e.name}", span))

    def e_SysVar(self, e: A.SysVar, scope):
        name, span = e.name, e.span
        if name in SYSVARS:
            return lambda fr: fr.rt.sysvars[name]
        if name in PORTS or name == TIMER:
            return _raiser(_err(f"{name} needs an index", span))
        return _raiser(_unsupported(f"system variable {name}", span))

    def e_Index(self, e: A.Index, scope):
        span = e.span
        idx = [self.expr(i, scope) for i in e.indices]
        if isinstance(e.base, A.SysVar) and (e.base.name in PORTS or e.base.name == TIMER):
            name = e.base.name
            if len(idx) != 1:
                return _raiser(_err(f"{name} takes one index", span))
            i0 = idx[0]
            if name == TIMER:
                def timer(fr):
                    n = _int_of(i0(fr), span)
                    rt = fr.rt
                    return round((rt.now - rt.timers.get(n, 0.0)) * 1000.0)

                return timer

            def port(fr):
                return fr.rt.io.read(name, _int_of(i0(fr), span))

            return port
        base = self.expr(e.base, scope)

        def index(fr):
            b = base(fr)
            ii = tuple(_int_of(f(fr), span) for f in idx)
            return _index_get(b, ii, span)

        return index

    def e_Field(self, e: A.Field, scope):
        base = self.expr(e.base, scope)
        name, span = e.name, e.span

        def field(fr):
            return _field_get(base(fr), name, span)

        return field

    def e_Edge(self, e: A.Edge, scope):
        val = self.expr(e.target, scope)
        cell = [None]
        edges = getattr(self, "_edges", None)
        if edges is not None:
            edges.append(cell)
        rising = e.rising

        def edge(fr):
            v = bool(val(fr))
            prev = cell[0]
            cell[0] = v
            if prev is None:
                return False
            return (v and not prev) if rising else (prev and not v)

        return edge

    def e_Unary(self, e: A.Unary, scope):
        f = self.expr(e.operand, scope)
        span = e.span
        if e.op == "NOT":
            def not_(fr):
                v = f(fr)
                if v is True or v is False:
                    return not v
                if type(v) is int:
                    return ~v
                raise _err(f"NOT needs a BOOLEAN or INTEGER, not {type_name(v)}", span)

            return not_
        if e.op == "-":
            def neg(fr):
                v = f(fr)
                t = type(v)
                if t is int:
                    if v == INT_MIN:
                        raise _err("integer overflow", span)
                    return -v
                if t is float:
                    return -v
                if t is Vector:
                    return Vector(-v.x, -v.y, -v.z)
                raise _err(f"'-' needs a number, not {type_name(v)}", span)

            return neg
        return f

    def e_Binary(self, e: A.Binary, scope):
        left, right = self.expr(e.left, scope), self.expr(e.right, scope)
        op, span = e.op, e.span
        impl = _BINARY.get(op)
        if impl is None:
            return _raiser(_err(f"unknown operator {op}", span))
        if op in ("+", "-", "*"):
            fast = {"+": lambda a, b: a + b, "-": lambda a, b: a - b,
                    "*": lambda a, b: a * b}[op]

            def arith(fr):
                a = left(fr)
                b = right(fr)
                if type(a) is int and type(b) is int:
                    v = fast(a, b)
                    if INT_MIN <= v <= INT_MAX:
                        return v
                    raise _err("integer overflow", span)
                return impl(a, b, span)

            return arith
        if op in ("<", "<=", ">", ">=", "=", "<>"):
            def rel(fr):
                return impl(left(fr), right(fr), span)

            return rel
        return lambda fr: impl(left(fr), right(fr), span)

    def e_Call(self, e: A.Call, scope):
        info = self._user_routine(e.name)
        if info is not None:
            call = self._call_gen(e.name, e.args, e.span, scope)
            return lambda fr: _run_sync(call(fr), e.name, e.span)
        return self.builtin_call(e.name, e.args, e.span, scope)

    def builtin_call(self, name: str, args, span: Span, scope, statement: bool = False):
        key = name.upper()
        if key == "VAR_UNINIT":
            if len(args) != 1:
                return _raiser(_err("VAR_UNINIT takes 1 argument", span))
            a = args[0]
            inner = self.expr(a, scope)

            def var_uninit(fr):
                try:
                    inner(fr)
                except PdlRuntimeError as exc:
                    if "uninitialized" in exc.message:
                        return True
                    raise
                return False

            return var_uninit
        b = BUILTINS.get(key)
        if b is None:
            if is_predefined(key, NameKind.BUILTIN):
                return _raiser(_unsupported(f"built-in routine {name}", span))
            return _raiser(_err(f"undeclared routine {name}", span))
        if not b.min_args <= len(args) <= b.max_args:
            return _raiser(_err(f"{name} takes {_arity(b)} arguments, {len(args)} given", span))
        # arguments a procedure only writes (out-only) are not read: they may be uninitialized
        argfns = [_none if i in b.out_only else self.expr(a, scope) for i, a in enumerate(args)]
        # (position in b.outs, setter): the procedure returns one value per entry of b.outs
        outs = [(k, self.setter(args[i], scope)) for k, i in enumerate(b.outs) if i < len(args)
                and _is_designator(args[i])]
        fn = b.fn
        rt = self.rt
        env = _Env(rt)

        if b.outs:
            def proc(fr):
                try:
                    res = fn(env, *[f(fr) for f in argfns])
                except BuiltinUnsupported as exc:
                    raise _unsupported(f"{name} ({exc})", span) from None
                except BuiltinError as exc:
                    raise _err(f"{name}: {exc}", span) from None
                for k, setter in outs:
                    setter(fr, res[k])

            return proc

        def func(fr):
            try:
                return fn(env, *[f(fr) for f in argfns])
            except BuiltinUnsupported as exc:
                raise _unsupported(f"{name} ({exc})", span) from None
            except BuiltinError as exc:
                raise _err(f"{name}: {exc}", span) from None

        return func

    # ------------------------------------------------------------ assignment targets
    def setter(self, e, scope: _Scope):
        span = e.span
        if isinstance(e, A.Paren):
            return self.setter(e.expr, scope)
        if isinstance(e, A.Name):
            key = e.name.upper()
            if key in scope.local_index:
                i = scope.local_index[key]
                t = scope.local_types.get(key, ANY)
                if t.kind == "INTEGER":
                    def set_local_int(fr, v):
                        if type(v) is not int:
                            v = t.coerce(v, span)
                        fr.loc[i] = v

                    return set_local_int

                def set_local(fr, v):
                    fr.loc[i] = t.coerce(v, span)

                return set_local
            cell = self.cp.cells.get(key)
            if cell is not None:
                t = self.cp.var_types[key]
                if t.kind == "INTEGER":
                    def set_glob_int(fr, v):
                        if type(v) is not int:
                            v = t.coerce(v, span)
                        cell.v = v

                    return set_glob_int

                def set_glob(fr, v):
                    cell.v = t.coerce(v, span)

                return set_glob
            if key in self.cp.consts or key in scope.consts or key in CONSTANTS:
                return _raiser2(_err(f"cannot assign to constant {e.name}", span))
            return _raiser2(_err(f"undeclared name {e.name}", span))
        if isinstance(e, A.SysVar):
            name = e.name
            if name in SYSVARS:
                if SYSVARS[name].read_only:
                    return _raiser2(_err(f"{name} is read-only", span))

                def set_sys(fr, v):
                    fr.rt.sysvars[name] = _check_sysvar(name, v, span)

                return set_sys
            return _raiser2(_unsupported(f"system variable {name}", span))
        if isinstance(e, A.Index):
            idx = [self.expr(i, scope) for i in e.indices]
            if isinstance(e.base, A.SysVar) and (e.base.name in PORTS or e.base.name == TIMER):
                name = e.base.name
                i0 = idx[0]
                if name == TIMER:
                    def set_timer(fr, v):
                        rt = fr.rt
                        rt.timers[_int_of(i0(fr), span)] = rt.now - _num_of(v, span) / 1000.0

                    return set_timer
                vtype, writable = PORTS[name]
                if not writable:
                    return _raiser2(_err(f"{name} is an input and cannot be assigned", span))

                def set_port(fr, v):
                    if vtype.value == "BOOLEAN" and v is not True and v is not False:
                        raise _err(f"{name} needs a BOOLEAN, not {type_name(v)}", span)
                    if vtype.value == "INTEGER" and type(v) is not int:
                        raise _err(f"{name} needs an INTEGER, not {type_name(v)}", span)
                    fr.rt.io.write(name, _int_of(i0(fr), span), v)

                return set_port
            base_get = self.expr_raw(e.base, scope)
            base_set = self.setter(e.base, scope)

            def set_index(fr, v):
                b = base_get(fr)
                ii = tuple(_int_of(f(fr), span) for f in idx)
                if isinstance(b, PdlArray):
                    off = b.offset(ii)
                    if off is None:
                        raise _err(f"index {_fmt_idx(ii)} out of range 1..{_fmt_dims(b.dims)}",
                                   span)
                    old = b.items[off]
                    b.items[off] = _coerce_like(old, v, span)
                    return
                if isinstance(b, JointPos):
                    if len(ii) != 1 or not 1 <= ii[0] <= len(b.values):
                        raise _err(f"index {_fmt_idx(ii)} out of range 1..{len(b.values)}", span)
                    vals = list(b.values)
                    vals[ii[0] - 1] = float(_num_of(v, span))
                    base_set(fr, JointPos(tuple(vals), b.arm))
                    return
                if b is UNINIT and isinstance(e.base, A.Name):
                    raise _err(f"variable {e.base.name} is uninitialized", span)
                raise _err(f"{type_name(b)} cannot be indexed", span)

            return set_index
        if isinstance(e, A.Field):
            base_get = self.expr_raw(e.base, scope)
            base_set = self.setter(e.base, scope)
            name = e.name

            def set_field(fr, v):
                b = base_get(fr)
                if isinstance(b, PdlRecord):
                    if name not in b.fields:
                        raise _err(f"record has no field {name}", span)
                    b.fields[name] = _coerce_like(b.fields[name], v, span)
                    return
                if isinstance(b, Position) and name in _POS_FIELDS:
                    if name == "CNFG":
                        if type(v) is not str:
                            raise _err("CNFG needs a STRING", span)
                        base_set(fr, b.with_field(name, v))
                    else:
                        base_set(fr, b.with_field(name, float(_num_of(v, span))))
                    return
                if b is UNINIT and isinstance(e.base, A.Name) and name in _POS_FIELDS:
                    raise _err(f"variable {e.base.name} is uninitialized", span)
                raise _err(f"{type_name(b)} has no field {name}", span)

            return set_field
        return _raiser2(_err("this expression cannot be assigned", span))

    def expr_raw(self, e, scope):
        """Like expr, but an uninitialized simple variable reads as UNINIT (for x.f := v)."""
        if isinstance(e, A.Name):
            key = e.name.upper()
            if key in scope.local_index:
                i = scope.local_index[key]
                return lambda fr: fr.loc[i]
            cell = self.cp.cells.get(key)
            if cell is not None:
                return lambda fr: cell.v
        return self.expr(e, scope)


# ====================================================================== helpers


class _Env:
    """What built-ins may see: the clock (s), the arm port, the seeded RNG, system variables."""

    __slots__ = ("rt",)

    def __init__(self, rt):
        self.rt = rt

    @property
    def now(self):
        return self.rt.now

    @property
    def arm(self):
        return self.rt.arm

    @property
    def rng(self):
        return self.rt.rng

    @property
    def sysvars(self):
        return self.rt.sysvars


_POS_FIELDS = frozenset({"X", "Y", "Z", "A", "E", "R", "CNFG"})
_MOTION_EVENTS = frozenset(k for k in A.EventKind if k not in (A.EventKind.BOOL,
                                                               A.EventKind.OTHER))


def _arity(b) -> str:
    return str(b.min_args) if b.min_args == b.max_args else f"{b.min_args} to {b.max_args}"


def _fmt_idx(ii) -> str:
    return ", ".join(map(str, ii))


def _fmt_dims(dims) -> str:
    return ", 1..".join(map(str, dims))


def _is_designator(a) -> bool:
    return isinstance(a, A.Name | A.Index | A.Field | A.SysVar)


def _noop(fr):
    return None


def _none(fr):
    return None


def _raiser(exc):
    def raise_(fr, *args):
        raise exc

    return raise_


def _raiser2(exc):
    def raise_(fr, v):
        raise exc

    return raise_


def _slice_pred():
    return _SLICE_YIELD


def _slice_yield() -> bool:
    return True


# The predicate yielded to end a time slice (always satisfied): the scheduler returns at once
# and resumes the program at the next step; a function run inside an expression ignores it.
_SLICE_YIELD = _slice_yield


def _tick(fr):
    fr.rt.slice_left -= 1


def _as_gen(waits: bool, fn):
    if waits:
        return fn

    def gen(fr):
        fn(fr)
        return
        yield  # pragma: no cover - makes this a generator

    return gen


def _sync_actions(gen_fn, span: Span):
    def run(fr):
        _run_sync(gen_fn(fr), "condition action", span)

    return run


def _drain(gen):
    """Run a call generator, discarding its result (call statement)."""
    yield from gen


def _run_sync(gen, name: str, span: Span):
    """Run a function call inside an expression: it must not wait."""
    try:
        while True:
            pred = next(gen)
            if pred is not None and pred():
                continue
            raise _unsupported(f"function {name} waits while called inside an expression", span)
    except StopIteration as stop:
        return stop.value


def _init_locals(info: RoutineInfo, loc: list) -> None:
    for name, i in info.local_index.items():
        if i >= len(info.params):
            t = info.local_types[name]
            loc[i] = t.initial()


def _int_of(v, span: Span) -> int:
    if type(v) is int:
        return v
    raise _err(f"an INTEGER is required, not {type_name(v)}", span)


def _num_of(v, span: Span):
    if type(v) in (int, float):
        return v
    raise _err(f"a number is required, not {type_name(v)}", span)


def _coerce_like(old, v, span: Span):
    if old is UNINIT:
        return copy_value(v)
    to = type(old)
    if to is float and type(v) is int:
        return float(v)
    if to is type(v) or (isinstance(old, PdlArray | PdlRecord) and type(v) is to):
        return copy_value(v)
    raise _err(f"cannot assign {type_name(v)} to {type_name(old)}", span)


def _index_get(b, ii, span):
    if isinstance(b, PdlArray):
        off = b.offset(ii)
        if off is None:
            raise _err(f"index {_fmt_idx(ii)} out of range 1..{_fmt_dims(b.dims)}", span)
        v = b.items[off]
        if v is UNINIT:
            raise _err(f"array element [{_fmt_idx(ii)}] is uninitialized", span)
        return v
    if isinstance(b, JointPos):
        if len(ii) != 1 or not 1 <= ii[0] <= len(b.values):
            raise _err(f"index {_fmt_idx(ii)} out of range 1..{len(b.values)}", span)
        return b.values[ii[0] - 1]
    if isinstance(b, str):
        raise _err("a STRING cannot be indexed (use STR_XTRT)", span)
    raise _err(f"{type_name(b)} cannot be indexed", span)


def _field_get(b, name: str, span: Span):
    if isinstance(b, Position):
        if name in _POS_FIELDS:
            return b.cnfg if name == "CNFG" else getattr(b, name.lower())
    elif isinstance(b, PdlRecord):
        if name in b.fields:
            v = b.fields[name]
            if v is UNINIT:
                raise _err(f"field {name} is uninitialized", span)
            return v
    elif isinstance(b, Vector) and name in ("X", "Y", "Z"):
        return getattr(b, name.lower())
    raise _err(f"{type_name(b)} has no field {name}", span)


def _check_sysvar(name: str, v, span: Span):
    spec = SYSVARS[name]
    k = spec.type.value
    if k == "REAL" and type(v) is int:
        v = float(v)
    if type_name(v) != k:
        raise _err(f"{name} needs a {k} value, not {type_name(v)}", span)
    if spec.lo is not None and not spec.lo <= v <= spec.hi:
        lo, hi = spec.lo, spec.hi
        raise _err(f"{name} := {format_value(v)} is out of range {lo:g}..{hi:g}", span)
    return v


def _snapshot(sv: dict) -> MotionVars:
    def e(group, name):
        return ENUM_NAME.get((group, sv[name]), str(sv[name]))

    return MotionVars(
        move_type=e("MOVE_TYPE", "$MOVE_TYPE"), lin_spd=float(sv["$LIN_SPD"]),
        rot_spd=float(sv["$ROT_SPD"]), spd_opt=e("SPD_OPT", "$SPD_OPT"),
        gen_ovr=float(sv["$GEN_OVR"]), arm_ovr=float(sv["$ARM_OVR"]),
        arm_spd_ovr=float(sv["$ARM_SPD_OVR"]), arm_acc_ovr=float(sv["$ARM_ACC_OVR"]),
        arm_dec_ovr=float(sv["$ARM_DEC_OVR"]), prog_spd_ovr=float(sv["$PROG_SPD_OVR"]),
        prog_acc_ovr=float(sv["$PROG_ACC_OVR"]), prog_dec_ovr=float(sv["$PROG_DEC_OVR"]),
        term_type=e("TERM_TYPE", "$TERM_TYPE"), tol_fine=float(sv["$TOL_FINE"]),
        tol_coarse=float(sv["$TOL_COARSE"]), tol_tout=float(sv["$TOL_TOUT"]),
        fly_type=e("FLY_TYPE", "$FLY_TYPE"), fly_per=float(sv["$FLY_PER"]),
        fly_dist=float(sv["$FLY_DIST"]), fly_traj=e("FLY_TRAJ", "$FLY_TRAJ"),
        ornt_type=e("ORNT_TYPE", "$ORNT_TYPE"), stress_per=float(sv["$STRESS_PER"]),
        tool=sv["$TOOL"], uframe=sv["$UFRAME"], base=sv["$BASE"],
        cnfg_care=bool(sv["$CNFG_CARE"]), turn_care=bool(sv["$TURN_CARE"]),
        sing_care=bool(sv["$SING_CARE"]),
    )


def _enable(cond, span: Span) -> None:
    if getattr(cond, "has_other", False):
        raise _unsupported("ERRORCLASS / ERRORNUM / EVENT / HOLD condition events",
                           getattr(cond, "span", span))
    cond.enabled = True
    cond.prev = {}
    for cell in cond.edges:
        cell[0] = None


# --------------------------------------------------------------------- binary operators


def _num2(a, b, op, span):
    ta, tb = type(a), type(b)
    if ta in (int, float) and tb in (int, float):
        return a, b
    raise _err(f"operator {op} needs numbers, not {type_name(a)} and {type_name(b)}", span)


def _add(a, b, span):
    if type(a) is Vector and type(b) is Vector:
        return Vector(a.x + b.x, a.y + b.y, a.z + b.z)
    a, b = _num2(a, b, "+", span)
    return a + b


def _sub(a, b, span):
    if type(a) is Vector and type(b) is Vector:
        return Vector(a.x - b.x, a.y - b.y, a.z - b.z)
    a, b = _num2(a, b, "-", span)
    return a - b


def _mul(a, b, span):
    if type(a) is Vector and type(b) is Vector:
        return a.x * b.x + a.y * b.y + a.z * b.z
    if type(a) is Vector and type(b) in (int, float):
        return Vector(a.x * b, a.y * b, a.z * b)
    if type(b) is Vector and type(a) in (int, float):
        return Vector(b.x * a, b.y * a, b.z * a)
    a, b = _num2(a, b, "*", span)
    return a * b


def _cross(a, b, span):
    if type(a) is Vector and type(b) is Vector:
        return Vector(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x)
    raise _err("operator # needs two VECTORs", span)


def _div(a, b, span):
    a, b = _num2(a, b, "/", span)
    if b == 0:
        raise _err("division by zero", span)
    return float(a) / float(b)


def _int2(a, b, op, span):
    if type(a) is int and type(b) is int:
        return a, b
    raise _err(f"operator {op} needs INTEGERs, not {type_name(a)} and {type_name(b)}", span)


def _idiv(a, b, span):
    a, b = _int2(a, b, "DIV", span)
    if b == 0:
        raise _err("division by zero", span)
    q = abs(a) // abs(b) * (1 if (a >= 0) == (b >= 0) else -1)  # truncates toward zero
    if not INT_MIN <= q <= INT_MAX:
        raise _err("integer overflow", span)
    return q


def _mod(a, b, span):
    a, b = _int2(a, b, "MOD", span)
    if b == 0:
        raise _err("division by zero", span)
    return a - b * (abs(a) // abs(b) * (1 if (a >= 0) == (b >= 0) else -1))


def _logic(op):
    def f(a, b, span):
        if (a is True or a is False) and (b is True or b is False):
            return {"AND": a and b, "OR": a or b, "XOR": a != b}[op]
        if type(a) is int and type(b) is int:
            return {"AND": a & b, "OR": a | b, "XOR": a ^ b}[op]
        raise _err(f"operator {op} needs two BOOLEANs or two INTEGERs, not {type_name(a)} and "
                   f"{type_name(b)}", span)

    return f


def _shift(op):
    def f(a, b, span):
        a, b = _int2(a, b, op, span)
        u = a & 0xFFFFFFFF
        b &= 31
        if op == "SHL":
            r = (u << b) & 0xFFFFFFFF
        elif op == "SHR":
            r = u >> b
        elif op == "ROL":
            r = ((u << b) | (u >> (32 - b))) & 0xFFFFFFFF
        else:
            r = ((u >> b) | (u << (32 - b))) & 0xFFFFFFFF
        return r - (1 << 32) if r & 0x80000000 else r

    return f


def _compare(op):
    import operator

    fn = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge,
          "=": operator.eq, "<>": operator.ne}[op]

    def f(a, b, span):
        ta, tb = type(a), type(b)
        if (ta in (int, float) and tb in (int, float)) or (ta is tb and ta in (str, bool)):
            if ta is bool and op not in ("=", "<>"):
                raise _err(f"operator {op} cannot compare BOOLEANs", span)
            return fn(a, b)
        if ta is tb and op in ("=", "<>") and ta in (Position, JointPos, Vector):
            return fn(a, b)
        raise _err(f"cannot compare {type_name(a)} with {type_name(b)}", span)

    return f


_BINARY = {
    "+": _add, "-": _sub, "*": _mul, "/": _div, "#": _cross, "DIV": _idiv, "MOD": _mod,
    "AND": _logic("AND"), "OR": _logic("OR"), "XOR": _logic("XOR"),
    "SHL": _shift("SHL"), "SHR": _shift("SHR"), "ROL": _shift("ROL"), "ROR": _shift("ROR"),
    **{op: _compare(op) for op in ("<", "<=", ">", ">=", "=", "<>")},
}


# --------------------------------------------------------------------- condition scan


def scan_condition(rt, run, cond) -> None:
    """Evaluate one enabled condition of ``run``; fire its actions when an event occurs."""
    fired = False
    for idx, (kind, ev, actions, span) in enumerate(cond.whens):
        hit = False
        if kind is A.EventKind.BOOL:
            v = ev(cond.frame)
            if v is not True and v is not False:
                raise _err(f"WHEN condition must be BOOLEAN, not {type_name(v)}", span)
            prev = cond.prev.get(idx, False)
            cond.prev[idx] = v
            hit = v and not prev  # fires when the expression becomes TRUE
        elif kind in _MOTION_EVENTS:
            if cond.motion_id is None:
                continue
            p = rt.arm.progress(cond.motion_id)
            started = p.state is not MotionState.PENDING
            ended = p.state in (MotionState.DONE, MotionState.CANCELLED, MotionState.FAILED)
            val = float(ev(cond.frame)) if ev is not None else 0.0
            if kind is A.EventKind.AT_START:
                cond_v = started
            elif kind is A.EventKind.AT_END:
                cond_v = ended
            elif kind is A.EventKind.TIME_AFTER_START:
                cond_v = started and p.elapsed * 1000.0 >= val
            elif kind is A.EventKind.TIME_BEFORE_END:
                cond_v = started and (ended or p.remaining * 1000.0 <= val)
            elif kind is A.EventKind.DISTANCE_AFTER_START:
                cond_v = started and p.travelled >= val
            else:
                cond_v = started and (ended or p.to_go <= val)
            prev = cond.prev.get(idx, False)
            cond.prev[idx] = cond_v
            hit = cond_v and not prev
        if hit:
            fired = True
            actions(cond.frame)
    if cond.motion_id is not None:
        p = rt.arm.progress(cond.motion_id)
        if p.state in (MotionState.DONE, MotionState.CANCELLED, MotionState.FAILED):
            # Enabled only for the duration of its motion.
            cond.enabled = False
            cond.motion_id = None
            return
    if fired and not cond.nodisable:
        cond.enabled = False
