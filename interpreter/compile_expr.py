"""Expressions and assignment targets: ``expr(e) -> f(frame) -> value``, ``setter(e) ->
f(frame, value)``, built-in calls and the binary operators.
"""


from __future__ import annotations

import operator

from vrc.interpreter import ast as A
from vrc.interpreter.builtins import BUILTINS, BuiltinError, BuiltinUnsupported
from vrc.interpreter.compile_base import (
    ANY,
    INT_MAX,
    INT_MIN,
    _arity,
    _check_sysvar,
    _coerce_like,
    _err,
    _fmt_dims,
    _fmt_idx,
    _int_of,
    _is_designator,
    _none,
    _num_of,
    _raiser,
    _raiser2,
    _run_sync,
    _Scope,
    _unsupported,
    type_name,
)
from vrc.interpreter.errors import PdlRuntimeError, Span
from vrc.interpreter.names import NameKind, is_predefined
from vrc.interpreter.sysvars import (
    CONSTANTS,
    DYNAMIC_SYSVARS,
    PORTS,
    PROGRAM_SYSVARS,
    SYSVARS,
    TIMER,
)
from vrc.interpreter.values import (
    UNINIT,
    JointPos,
    PdlArray,
    PdlPath,
    PdlRecord,
    Position,
    Vector,
)


class ExprMixin:
    """Compiles expressions, built-in calls and assignment targets."""

    def hoisted(self, compile_fn):
        """Compile with hoisting of user function calls: ``(fn, hoists)``; with hoists, run
        ``_run_hoists(fr, hoists)`` (a generator) before calling ``fn(fr)``."""
        saved = getattr(self, "_hoists", None)
        self._hoists = []
        try:
            fn = compile_fn()
            hoists = tuple(self._hoists)
        finally:
            self._hoists = saved
        return fn, hoists

    def cond(self, e, scope, what: str):
        f = self.expr(e, scope)
        span = e.span
        if getattr(f, "boolean", False):
            return f

        def c(fr):
            v = f(fr)
            if v is True or v is False:
                return v
            raise _err(f"{what} condition must be BOOLEAN, not {type_name(v)}", span)

        return c

    def expr(self, e, scope: _Scope, consts_extra: dict | None = None):
        method = getattr(self, "e_" + type(e).__name__, None)
        if method is None:  # an expression no compiler module handles yet: fails when reached
            return _raiser(_unsupported(f"the {type(e).__name__} expression", e.span))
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
            return self._user_function(call, e.name, span)
        if key in BUILTINS:
            return self.builtin_call(e.name, (), span, scope)
        if is_predefined(key, NameKind.CONSTANT) or is_predefined(key, NameKind.BUILTIN):
            return _raiser(_unsupported(f"predefined name {e.name}", span))
        return _raiser(_err(f"undeclared name {e.name}", span))

    def e_SysVar(self, e: A.SysVar, scope):
        name, span = e.name, e.span
        if name in PROGRAM_SYSVARS:
            return lambda fr: fr.run.sv[name]
        if name in DYNAMIC_SYSVARS:
            return lambda fr: fr.rt.dynamic_sysvar(name, fr.run, span)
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
                if isinstance(e.indices[0], A.IntLit):  # $TIMER[1]: the usual, index known
                    k = e.indices[0].value

                    def timer_k(fr):
                        rt = fr.rt
                        return round((rt.now - rt.timers.get(k, 0.0)) * 1000.0)

                    return timer_k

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
        if op in ("+", "-") and isinstance(e.right, A.IntLit):
            # `n + 1`, `i - 1`: the commonest arithmetic in loops, without a second call
            k = e.right.value if op == "+" else -e.right.value

            def arith_k(fr):
                a = left(fr)
                if type(a) is int:
                    v = a + k
                    if INT_MIN <= v <= INT_MAX:
                        return v
                    raise _err("integer overflow", span)
                return impl(a, right(fr), span)

            return arith_k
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
            fn = _RELATIONS[op]
            if isinstance(e.right, A.IntLit | A.RealLit):  # `$TIMER[1] < 1000`: a constant
                kb = e.right.value
                k_timer = _timer_index(e.left)
                if k_timer is not None:  # the polling loop's test: the timer read inline
                    def timer_rel(fr):
                        rt = fr.rt
                        return fn(round((rt.now - rt.timers.get(k_timer, 0.0)) * 1000.0), kb)

                    timer_rel.boolean = True
                    return timer_rel

                def rel_k(fr):
                    a = left(fr)
                    ta = type(a)
                    if ta is int or ta is float:
                        return fn(a, kb)
                    return impl(a, kb, span)

                rel_k.boolean = True
                where = self._variable_slot(e.left, scope)
                if where is None:
                    return rel_k
                # `i < 100`: the variable read inline; uninitialized or not a number: rel_k
                # reports it as usual
                if where[0] == "L":
                    i = where[1]

                    def local_rel(fr):
                        a = fr.loc[i]
                        ta = type(a)
                        if ta is int or ta is float:
                            return fn(a, kb)
                        return rel_k(fr)

                    local_rel.boolean = True
                    return local_rel
                cell = where[1]

                def global_rel(fr):
                    a = cell.v
                    ta = type(a)
                    if ta is int or ta is float:
                        return fn(a, kb)
                    return rel_k(fr)

                global_rel.boolean = True
                return global_rel

            def rel(fr):
                a = left(fr)
                b = right(fr)
                ta, tb = type(a), type(b)
                if (ta is int or ta is float) and (tb is int or tb is float):
                    return fn(a, b)  # numbers: what _compare does first, without its call
                return impl(a, b, span)

            rel.boolean = True  # always a BOOLEAN (or an error): WHILE/IF need no check
            return rel
        if op == "MOD":
            def mod(fr):
                a = left(fr)
                b = right(fr)
                if type(a) is int and type(b) is int and b:
                    r = a % b  # Python's floors; PDL2's truncates (the sign of a)
                    return r - b if r and (a < 0) != (b < 0) else r
                return impl(a, b, span)

            return mod
        return lambda fr: impl(left(fr), right(fr), span)

    def _variable_slot(self, e, scope):
        """Where variable ``e`` is stored, resolved as :meth:`e_Name` resolves it: ``("L",
        index)`` of a local, ``("G", cell)`` of a program variable; None when ``e`` is not a
        variable's name."""
        if not isinstance(e, A.Name):
            return None
        key = e.name.upper()
        if key in scope.local_index:
            return ("L", scope.local_index[key])
        extra = getattr(self, "_consts_extra", None) or {}
        if key in scope.consts or key in extra:
            return None
        cell = self.cp.cells.get(key)
        return None if cell is None else ("G", cell)

    def e_Call(self, e: A.Call, scope):
        info = self._user_routine(e.name)
        if info is not None:
            call = self._call_gen(e.name, e.args, e.span, scope)
            return self._user_function(call, e.name, e.span)
        return self.builtin_call(e.name, e.args, e.span, scope)

    def _user_function(self, call, name: str, span: Span):
        """A user function called in an expression: hoisted when the statement being compiled
        collects hoists (it may then wait, e.g. a READ inside), else run through at once."""
        hoists = getattr(self, "_hoists", None)
        if hoists is not None and not self.in_action:
            slot = id(call)
            hoists.append((slot, call))
            return lambda fr: fr.hoist[slot]
        return lambda fr: _run_sync(call(fr), name, span)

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
        if b.outs and b.ret is None and not statement:
            written = ", ".join(str(i + 1) for i in b.outs)
            return _raiser(_err(f"{name} is a procedure (it sets argument {written}), not a "
                                f"function: call it as a statement", span))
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

        if b.outs and b.ret is not None:  # a function that also writes arguments (ERR_STR)
            def func_outs(fr):
                try:
                    res = fn(env, *[f(fr) for f in argfns])
                except BuiltinUnsupported as exc:
                    raise _unsupported(f"{name} ({exc})", span) from None
                except BuiltinError as exc:
                    raise _err(f"{name}: {exc}", span) from None
                for k, setter in outs:
                    setter(fr, res[k + 1])
                return res[0]

            return func_outs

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

                if name in PROGRAM_SYSVARS:
                    def set_prog_sys(fr, v):
                        fr.run.sv[name] = _check_sysvar(name, v, span)

                    return set_prog_sys

                def set_sys(fr, v):
                    fr.rt.sysvars[name] = _check_sysvar(name, v, span)

                return set_sys
            if name in DYNAMIC_SYSVARS:
                return _raiser2(_err(f"{name} is read-only", span))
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
            elem_t = self._designator_type(e, scope)  # declared element type (None: unknown)
            if elem_t is not None and elem_t.kind == "ANY":
                elem_t = None
            base_t = self._designator_type(e.base, scope)
            fresh_jointpos = base_t is not None and base_t.kind == "JOINTPOS"

            def set_index(fr, v):
                b = base_get(fr)
                if b is UNINIT and fresh_jointpos:
                    # an element of a JOINTPOS never assigned: the others read as 0 (vrc's
                    # choice; the controller's own value is not documented publicly)
                    data = getattr(fr.rt.arm, "arm_data", None)
                    b = JointPos((0.0,) * (data(1).dof if data is not None else 6))
                ii = tuple(_int_of(f(fr), span) for f in idx)
                if isinstance(b, NodeList):
                    node = _index_get(b, ii, span)
                    if not isinstance(v, PdlRecord) or v.type_name != node.type_name:
                        raise _err(f"a PATH node needs a {node.type_name} node", span)
                    b.path.nodes[ii[0] - 1] = v.copy()
                    return
                if isinstance(b, PdlArray):
                    off = b.offset(ii)
                    if off is None:
                        raise _err(f"index {_fmt_idx(ii)} out of range 1..{_fmt_dims(b.dims)}",
                                   span)
                    old = b.items[off]
                    b.items[off] = elem_t.coerce(v, span) if elem_t is not None and \
                        old is UNINIT else _coerce_like(old, v, span)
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
            field_t = self._designator_type(e, scope)  # declared field type (None: unknown)
            if field_t is not None and field_t.kind == "ANY":
                field_t = None

            def set_field(fr, v):
                b = base_get(fr)
                if isinstance(b, PdlRecord):
                    if name not in b.fields:
                        raise _err(f"record has no field {name}", span)
                    old = b.fields[name]
                    b.fields[name] = field_t.coerce(v, span) if field_t is not None and \
                        old is UNINIT else _coerce_like(old, v, span)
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


def _index_get(b, ii, span):
    if isinstance(b, NodeList):
        nodes = b.path.nodes
        if len(ii) != 1 or not 1 <= ii[0] <= len(nodes):
            raise _err(f"node {_fmt_idx(ii)} out of range 1..{len(nodes)} of the PATH", span)
        return nodes[ii[0] - 1]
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


class NodeList:
    """``path.NODE``: the nodes of a PATH, indexable as ``path.NODE[i]`` (1-based); a node is
    returned by reference so that ``path.NODE[i].field := v`` changes the path."""

    __slots__ = ("path",)

    def __init__(self, path: PdlPath):
        self.path = path


def _field_get(b, name: str, span: Span):
    if isinstance(b, PdlPath):
        if name == "NODE":
            return NodeList(b)
        if name == "FRM_TBL":
            return b.frm_tbl
        if name == "COND_TBL":
            return b.cond_tbl
    elif isinstance(b, Position):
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


_RELATIONS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge,
              "=": operator.eq, "<>": operator.ne}

_BINARY = {
    "+": _add, "-": _sub, "*": _mul, "/": _div, "#": _cross, "DIV": _idiv, "MOD": _mod,
    "AND": _logic("AND"), "OR": _logic("OR"), "XOR": _logic("XOR"),
    "SHL": _shift("SHL"), "SHR": _shift("SHR"), "ROL": _shift("ROL"), "ROR": _shift("ROR"),
    **{op: _compare(op) for op in ("<", "<=", ">", ">=", "=", "<>")},
}


def _timer_index(e) -> int | None:
    """k of a ``$TIMER[k]`` read with an integer literal index (as ``e_Index`` compiles it to
    ``timer_k``), else None."""
    if (isinstance(e, A.Index) and isinstance(e.base, A.SysVar) and e.base.name == TIMER
            and len(e.indices) == 1 and isinstance(e.indices[0], A.IntLit)):
        return e.indices[0].value
    return None
