"""AST -> Python closures for the stepped runtime (see :mod:`interpreter.runtime`).

Expressions compile to ``f(frame) -> value``. A statement compiles to ``(waits, fn)``: when
``waits`` is False, ``fn(frame)`` runs it; otherwise ``fn(frame)`` is a generator that yields
wait predicates. Control transfer uses exceptions (GOTO, RETURN, EXIT CYCLE), caught by the
block that owns the label, the routine call and the cycle loop respectively.

The compiler is one class, :class:`_Compiler`, assembled from one mixin per concern; a
statement ``s`` of AST class ``X`` is compiled by the method ``s_X`` and an expression by
``e_X`` (found with ``getattr``), whichever mixin defines it:

- :mod:`~interpreter.compile_base`: cells, frames, types, control exceptions, helpers;
- :mod:`~interpreter.compile_expr`: expressions, built-in calls, assignment targets;
- :mod:`~interpreter.compile_stmt`: blocks, control flow, routine calls, program statements;
- :mod:`~interpreter.compile_loops`: WHILE, REPEAT, FOR and their fused forms;
- :mod:`~interpreter.compile_motion`: MOVE, hands, arm statements;
- :mod:`~interpreter.compile_cond`: condition handlers and their scan;
- :mod:`~interpreter.compile_devices`: WRITE / READ / OPEN FILE / CLOSE FILE.

A new group of statements goes into a module of its own with a mixin class of ``s_X``
methods, added to the bases of :class:`_Compiler` below. This module keeps the declarations
(constants, types, variables, routines) and the main body.
"""

from __future__ import annotations

from vrc.interpreter import ast as A
from vrc.interpreter.compile_base import (
    ANY,
    Cell,
    Frame,
    RoutineInfo,
    _as_gen,
    _ExitCycle,
    _Return,
    _Scope,
    _slice_pred,
    _Type,
)
from vrc.interpreter.compile_cond import CondMixin, ErrorEventMixin
from vrc.interpreter.compile_devices import DeviceMixin
from vrc.interpreter.compile_events import EventsMixin
from vrc.interpreter.compile_expr import ExprMixin
from vrc.interpreter.compile_loops import LoopMixin
from vrc.interpreter.compile_motion import MotionMixin
from vrc.interpreter.compile_stmt import StmtMixin
from vrc.interpreter.values import UNINIT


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


class _Compiler(EventsMixin, ExprMixin, StmtMixin, LoopMixin, MotionMixin, CondMixin,
                ErrorEventMixin, DeviceMixin):
    """Compiles one program; each mixin contributes the ``s_X`` / ``e_X`` methods of its concern."""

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
            # ARRAY[*] (open, routine parameters only): None takes any size
            dims = tuple(None if isinstance(d, A.OpenDim) else int(self.const_value(d, consts))
                         for d in t.dims)
            return _Type("ARRAY", dims=dims, elem=self.type_of(t.elem, consts))
        if isinstance(t, A.PathType):
            node = self.cp.types.get(t.node.upper())
            names = tuple(f.name.upper() for f in node.fields) if node is not None else ()
            return _Type("PATH", rec=t.node.upper(), fields=names)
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
        imported = self.import_names()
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
            if info.node.body is not None and id(info) not in imported:
                scope = _Scope(info)
                waits, body = self.block(info.node.body, scope)
                info.body = _as_gen(waits, body)
        cp.main = self.main_body(node)

    def import_names(self) -> set[int]:
        """Link the exported names of each ``IMPORT 'x'`` whose program ``x`` is loaded.

        ``x``'s types, its GLOBAL (or EXPORTED FROM x) variables and its exported routines
        become usable here as if declared EXPORTED FROM x: the same cells and the routines
        compiled in ``x`` (they run with ``x``'s data). The program's own declarations, made
        after, take precedence. Returns the ids of the linked routines (not compiled again).
        """
        cp, rt = self.cp, self.rt
        linked: set[int] = set()
        for imp in cp.node.import_decls:
            other = rt.compiled.get(imp.name.upper())
            if other is None or other is cp:
                continue  # absent: a name it would provide fails when reached
            owner = other.node.name.upper()
            for t in other.node.types:
                cp.types.setdefault(t.name.upper(), t)
            for v in other.node.vars:
                key = v.name.upper()
                exported = v.is_global or (v.exported_from or "").upper() == owner
                cell = rt.exported.get((owner, key))
                if exported and cell is not None and key not in cp.cells:
                    cp.cells[key] = cell
                    cp.var_types[key] = other.var_types[key]
            for r in other.node.routines:
                key = r.name.upper()
                info = other.routines.get(key)
                if (r.exported_from or "").upper() == owner and info is not None \
                        and key not in cp.routines:
                    cp.routines[key] = info
                    linked.add(id(info))
        return linked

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
