"""PDL2 source text -> :class:`interpreter.ast.Program`.

The grammar lives in ``pdl2.lark`` (LALR, contextual lexer, case-insensitive). The AST is built
while parsing: every grammar rule's reduction calls a method of :class:`_Builder` directly (no
parse tree is built, no second pass), which only builds AST nodes with spans. A node's span runs
from the first to the last token of its rule, keywords included (what lark's
``propagate_positions`` gives, computed here from the reduced children). Syntax errors become
:class:`~interpreter.errors.PdlSyntaxError` with the offending token's span.
"""

from __future__ import annotations

import gc
import re
import sys
import threading
from functools import lru_cache
from importlib import resources

from lark import Lark, Token, Tree
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken
from lark.lexer import LexerState, TextSlice
from lark.parsers.lalr_analysis import Shift
from vrc.interpreter import ast as A
from vrc.interpreter.errors import PdlSyntaxError, Span

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1

_STMT_TYPES = tuple(t for t in A.Stmt.__args__)  # every statement node class


@lru_cache(maxsize=1)
def _lark() -> _Engine:
    """The LALR parser (built once) with its reductions wired to one :class:`_Builder`."""
    grammar = resources.files("vrc.interpreter").joinpath("pdl2.lark").read_text(encoding="utf-8")
    lark = Lark(
        grammar,
        parser="lalr",
        lexer="contextual",
        propagate_positions=False,  # spans are computed by _Builder from the raw children
        maybe_placeholders=True,
        start=["start", "statement"],
        cache=True,  # the grammar analysis (~0.3 s) is cached in the temp directory
    )
    return _Engine(lark)


class _Engine:
    """lark's LALR tables and contextual lexer, driven by a lean loop of our own.

    lark builds the grammar, the parse table and the lexers; the loop below replaces its
    ParserState (which builds a parse tree, and whose transformer hook cannot pass positions):
    each reduction calls the :class:`_Builder` method of its rule with lark's child filter
    (keyword tokens dropped, None placeholders) applied, and a ``?rule`` that always has a
    single child passes it through without a call. Written against lark 1.3.
    """

    def __init__(self, lark: Lark):
        self.lark = lark
        self.builder = builder = _Builder()
        frontend = lark.parser
        self.lexer = frontend.lexer
        self.scanners = _Scanners(self.lexer.lexers)
        table = frontend.parser._parse_table
        self.start_states = table.start_states
        self.end_states = table.end_states
        calls = {}
        for rule, chain in lark._parse_tree_builder.rule_builders:
            # plain interned strings: lark's names are Tokens, whose == is a Python method
            origin = sys.intern(str(rule.origin.name))
            size = len(rule.expansion)
            call = _callback(builder, rule, chain)
            if size == 1 and getattr(call, "passes_child", None) == 0:
                call = None  # unit rule: nothing to do but change state (see parse)
            calls[rule] = (size, origin, call)
        # state -> terminal or rule name -> (True, next state) | (False, (size, origin, call));
        # call None: a unit rule whose result is its only child
        self.states = {
            st: {sys.intern(str(sym)): (True, arg) if act is Shift else (False, calls[arg])
                 for sym, (act, arg) in row.items()}
            for st, row in table.states.items()
        }

    def parse(self, text: str, start: str):
        try:
            return self._parse(text, start, self._tokens)
        except _LexFallback:
            # Not lexable here: lark's own lexer finds the same tokens and gives the error.
            return self._parse(text, start, self._lark_tokens)

    def _lark_tokens(self, text: str, position: _Position):
        return self.lexer.lex(LexerState(TextSlice.cast_from(text)), position)

    def _tokens(self, text: str, position: _Position):
        """lark's contextual lexing (same per-state regexes, same callbacks), minus overhead.

        Raises :class:`_LexFallback` where no terminal matches (an error, reported by lark).
        """
        scanners = self.scanners
        stack = position.stack
        new = str.__new__
        pos, line, line_start, n = 0, 1, 0, len(text)
        while pos < n:
            regex, newline_types, ignore_types, callbacks = scanners[stack[-1]]
            m = regex.match(text, pos)
            if m is None or m.end() == pos:
                raise _LexFallback
            value = m.group(0)
            ttype = m.lastgroup
            start, start_line = pos, line
            column = pos - line_start + 1
            if ttype in newline_types:
                k = value.count("\n")
                if k:
                    line += k
                    line_start = pos + value.rindex("\n") + 1
            pos = m.end()
            if ttype in ignore_types:
                continue
            tok = new(Token, value)
            tok.type, tok.value, tok.start_pos = ttype, value, start
            tok.line, tok.column = start_line, column
            tok.end_line, tok.end_column, tok.end_pos = line, pos - line_start + 1, pos
            if callbacks and ttype in callbacks:
                tok = callbacks[ttype](tok)  # lark's keyword-vs-NAME resolution
            yield tok

    def _parse(self, text: str, start: str, tokens):
        states = self.states
        state_stack = [self.start_states[start]]
        value_stack: list = []
        position = _Position(state_stack)
        token = None
        for token in tokens(text, position):
            ttype = token.type
            while True:
                try:
                    shift, arg = states[state_stack[-1]][ttype]
                except KeyError:
                    raise self._unexpected(token, state_stack[-1]) from None
                if shift:
                    state_stack.append(arg)
                    value_stack.append(token)
                    break
                size, origin, call = arg
                if call is None:  # a unit ?rule: its one child stays on the stack as the result
                    state_stack.pop()
                elif size:
                    children = value_stack[-size:]
                    del state_stack[-size:]
                    del value_stack[-size:]
                    value_stack.append(call(children))
                else:
                    value_stack.append(call([]))
                state_stack.append(states[state_stack[-1]][origin][1])
        end = Token.new_borrow_pos("$END", "", token) if token else Token("$END", "", 0, 1, 1)
        end_state = self.end_states[start]
        while True:
            try:
                shift, arg = states[state_stack[-1]]["$END"]
            except KeyError:
                raise self._unexpected(end, state_stack[-1]) from None
            size, origin, call = arg
            if call is None:
                state_stack.pop()
            elif size:
                children = value_stack[-size:]
                del state_stack[-size:]
                del value_stack[-size:]
                value_stack.append(call(children))
            else:
                value_stack.append(call([]))
            state_stack.append(states[state_stack[-1]][origin][1])
            if state_stack[-1] == end_state:
                return value_stack[-1]

    def _unexpected(self, token: Token, state: int) -> UnexpectedToken:
        expected = {s for s in self.states[state] if s.isupper()}
        return UnexpectedToken(token, expected)


class _Scanners(dict):
    """LALR state -> (regex, newline types, ignore types, callbacks) of its contextual lexer,
    built on first use: compiling all ~185 per-state regexes up front cost every start (`vrc
    check` of a short program) more than the parse."""

    def __init__(self, lexers: dict):
        super().__init__()
        self._lexers = lexers

    def __missing__(self, st):
        basic = self._lexers[st]
        scanner = basic.scanner
        if len(scanner._mres) != 1 or any(t in basic.callback for t in basic.ignore_types):
            raise RuntimeError("pdl2.lark: unexpected lexer layout (lark version?)")
        entry = self[st] = (scanner._mres[0], frozenset(basic.newline_types),
                            frozenset(basic.ignore_types), dict(basic.callback))
        return entry


class _LexFallback(Exception):
    """The fast lexer found no token: let lark's lexer produce the exact error."""


class _Position:
    """What lark's contextual lexer asks of the parser: the present LALR state."""

    __slots__ = ("stack",)

    def __init__(self, stack: list):
        self.stack = stack

    @property
    def position(self) -> int:
        return self.stack[-1]


def _callback(builder: _Builder, rule, chain):
    """The reduction of ``rule``: the builder method of its name (or alias), or pass-through."""
    name = rule.alias or rule.options.template_source or rule.origin.name
    kept = [i for i, sym in enumerate(rule.expansion)
            if rule.options.keep_all_tokens or not (sym.is_term and sym.filter_out)]
    if (rule.options.expand1 and not rule.alias and len(kept) == 1
            and not any(rule.options.empty_indices or ())):
        index = kept[0]  # a ?rule with one child: that child is the result (no span needed)

        def child(children):
            return children[index]

        child.passes_child = index
        return child
    method = None if name.startswith("_") else getattr(builder, name, None)
    fn = _inline(method) if method is not None else _tree(name)
    for wrap in chain:
        fn = wrap(fn)
    return _with_raw(builder, fn)


def _inline(method):
    def call(children):
        return method(*children)

    return call


def _tree(name: str):
    def build(children):  # a rule without a builder method (none in pdl2.lark today)
        return Tree(name, children)

    return build


def _with_raw(builder, fn):
    def reduce(children):
        builder._raw = children  # for _Builder._sp: the unfiltered children of this rule
        return fn(children)

    return reduce


def _unescape(body: str) -> str:
    # PDL2 escapes: \\ is a backslash, \nnn a decimal character code; others stay verbatim.
    if "\\" not in body:
        return body
    return re.sub(r"\\(\\|\d{1,3})", _unescape_one, body)


def _unescape_one(m) -> str:
    return "\\" if m.group(1) == "\\" else chr(int(m.group(1)) % 256)


def _stmts(items) -> tuple:
    return tuple(x for x in items if isinstance(x, _STMT_TYPES))


def _start(items):
    """(line, col) of the first positioned item (token, node with a span, nested list)."""
    for c in items:
        if type(c) is Token:
            return c.line, c.column
        sp = c if type(c) is Span else getattr(c, "span", None)
        if sp is not None:
            if sp.line:
                return sp.line, sp.col
        elif type(c) is list or type(c) is tuple:
            r = _start(c)
            if r is not None:
                return r
    return None


def _end(items):
    """(end_line, end_col) of the last positioned item."""
    for c in reversed(items):
        if type(c) is Token:
            return c.end_line, c.end_column
        sp = c if type(c) is Span else getattr(c, "span", None)
        if sp is not None:
            if sp.line:
                return sp.end_line, sp.end_col
        elif type(c) is list or type(c) is tuple:
            r = _end(c)
            if r is not None:
                return r
    return None


class _Part(tuple):
    """An intermediate result (``FOR ARM[n]``, ``CONDITION[n]``, ...) that keeps its span."""

    def __new__(cls, items, span: Span):
        self = super().__new__(cls, items)
        self.span = span
        return self


class _Body(dict):
    """The keyword arguments of a MOVE body, with the span of its rule."""

    __slots__ = ("span",)


class _Builder:
    """Builds AST nodes; no checking beyond what literal syntax needs.

    Each method receives the rule's children after lark's filtering (anonymous keywords
    dropped, ``None`` for absent optional items); :meth:`_sp` gives the span of the rule being
    reduced, from the unfiltered children in :attr:`_raw`.
    """

    def __init__(self):
        self.file = "<string>"
        self._raw: list = []
        self.callbacks = None

    def _sp(self) -> Span:
        raw = self._raw
        a = _start(raw)
        if a is None:
            return Span(self.file, 0, 0, 0, 0)
        b = _end(raw)
        return Span(self.file, a[0], a[1], b[0], b[1])

    def _tsp(self, tok: Token) -> Span:
        return Span(self.file, tok.line, tok.column, tok.end_line, tok.end_column)

    # ---------------------------------------------------------------- program
    def start(self, program):
        return program

    def statement(self, stmt):
        return stmt

    def program(self, name, *rest):
        attrs: tuple = ()
        imports, consts, types, vars_, routines = [], [], [], [], []
        main = None
        for item in rest:
            if isinstance(item, list):
                attrs = tuple(item)
            elif isinstance(item, A.Routine):
                routines.append(item)
            elif isinstance(item, tuple):
                tag = item[0]
                if tag == "import":
                    imports.append(item[1])
                elif tag == "const":
                    consts.extend(item[1])
                elif tag == "type":
                    types.extend(item[1])
                elif tag == "var":
                    vars_.extend(item[1])
                elif tag == "main":
                    main = item
        _, cycle, body, end_name, end_span = main
        return A.Program(
            str(name), attrs, tuple(imports), tuple(consts), tuple(types), tuple(vars_),
            tuple(routines), body, cycle, end_name, end_span, self._sp(),
        )

    def prog_attrs(self, *attrs):
        return list(attrs)

    def prog_attr(self, name, value):
        return A.ProgAttr(str(name).upper(), value, self._sp())

    def prog_attr_amp(self, tok):
        return A.ProgAttr(str(tok).upper(), None, self._sp())

    def import_stmt(self, s):
        return ("import", _unescape(str(s)[1:-1]))

    def const_section(self, *decls):
        return ("const", decls)

    def const_decl(self, name, value):
        return A.ConstDecl(str(name), value, self._tsp(name))

    def type_section(self, *decls):
        return ("type", decls)

    def record_decl(self, name, _glob, *fields):
        flat = tuple(f for fl in fields for f in fl)
        return A.RecordDecl(str(name), flat, False, self._tsp(name))

    def field_decl(self, names, type_):
        return [A.FieldDecl(str(n), type_, self._tsp(n)) for n in names]

    def nodedef_decl(self, name, *fields):
        return A.RecordDecl(str(name), tuple(f for fl in fields for f in fl), True, self._tsp(name))

    def node_sys_field(self, tok, *_rest):
        return [A.FieldDecl(str(tok), None, self._tsp(tok))]

    def node_user_field(self, names, type_, *_rest):
        return [A.FieldDecl(str(n), type_, self._tsp(n)) for n in names]

    def var_section(self, *decls):
        return ("var", [d for group in decls for d in group])

    def var_decl(self, names, type_, *attrs):
        init, nosave, exported, glob = None, False, None, False
        for tag, val in attrs:
            if tag == "init":
                init = val
            elif tag == "nosave":
                nosave = True
            elif tag == "exported":
                exported = val
            elif tag == "global":
                glob = True
        return [A.VarDecl(str(n), type_, init, nosave, exported, glob, self._tsp(n)) for n in names]

    def name_list(self, *names):
        return list(names)

    def attr_init(self, e):
        return ("init", e)

    def attr_nosave(self, *_):
        return ("nosave", None)

    def attr_global(self, *_):
        return ("global", None)

    def attr_noteach(self, *_):
        return ("noteach", None)

    def attr_exported(self, name):
        return ("exported", str(name))

    def simple_type(self, name, size, *arm):
        return A.SimpleType(str(name).upper(), size, arm[0][1] if arm else None, self._sp())

    def array_type(self, dims, elem):
        return A.ArrayType(tuple(dims), elem, self._sp())

    def path_type(self, name):
        return A.PathType(str(name), self._sp())

    def for_arm(self, e):
        return _Part(("arm", e), self._sp())

    for_arm_simple = for_arm
    arm_sel = for_arm

    # ---------------------------------------------------------------- routines
    def routine_head(self, name, *rest):
        params, rest = (rest[0], rest[1:]) if isinstance(rest[0], list) else ([], rest)
        ret, frm, _glob = rest
        return (name, tuple(params), ret, str(frm))

    def routine_head_body(self, name, *rest):
        params, rest = (rest[0], rest[1:]) if rest and isinstance(rest[0], list) else ([], rest)
        return (name, tuple(params), rest[0] if rest else None, None)

    def routine_decl(self, head):
        name, params, ret, frm = head
        return A.Routine(str(name), params, ret, frm, (), (), None, None, self._tsp(name))

    def routine_def(self, head, *rest):
        name, params, ret, frm = head
        consts, vars_, body, end = [], [], (), None
        for item in rest:
            if isinstance(item, tuple) and item[0] == "const":
                consts.extend(item[1])
            elif isinstance(item, tuple) and item[0] == "var":
                vars_.extend(item[1])
            elif isinstance(item, tuple) and item[0] == "body":
                body = item[1]
            elif isinstance(item, Token):
                end = str(item)
        return A.Routine(str(name), params, ret, frm, tuple(consts), tuple(vars_), body, end,
                         self._tsp(name))

    def params(self, *groups):
        return [p for g in groups for p in g]

    def param_group(self, names, type_):
        return [A.Param(str(n), type_, self._tsp(n)) for n in names]

    def body_block(self, *stmts):
        return ("body", _stmts(stmts))

    def main_body(self, *items):
        cycle = bool(items) and isinstance(items[0], Token) and items[0].type == "CYCLE_KW"
        end = [t for t in items if isinstance(t, Token) and t.type == "NAME"][-1]
        return ("main", cycle, _stmts(items), str(end), self._tsp(end))

    # ---------------------------------------------------------------- statements
    def label(self, name):
        return A.Label(str(name), self._tsp(name))

    def assign(self, target, value):
        return A.Assign(target, value, self._sp())

    def call_stmt(self, name):
        return A.CallStmt(str(name), (), self._sp())

    def call_stmt_args(self, name, args):
        return A.CallStmt(str(name), tuple(args or ()), self._sp())

    def goto_stmt(self, name):
        return A.Goto(str(name), self._sp())

    def return_stmt(self, value):
        return A.Return(value, self._sp())

    def exit_cycle(self):
        return A.ExitCycle(self._sp())

    def cycle_stmt(self, _tok):
        return A.CycleMark(self._sp())

    def delay_stmt(self, e):
        return A.Delay(e, self._sp())

    def wait_for(self, e):
        return A.WaitFor(e, self._sp())

    def wait_sem(self, d):
        return A.SemStmt(A.SemOp.WAIT, d, self._sp())

    def signal_stmt(self, d):
        return A.SemStmt(A.SemOp.SIGNAL, d, self._sp())

    def cancel_sem(self, d):
        return A.SemStmt(A.SemOp.CANCEL, d, self._sp())

    def write_stmt(self, lun, items):
        return A.Write(lun, tuple(items or ()), self._sp())

    def read_stmt(self, lun, items):
        return A.Read(lun, tuple(items or ()), self._sp())

    def write_items(self, *items):
        return list(items)

    def write_item(self, e, *fmt):
        width = fmt[0] if fmt else None
        prec = fmt[1] if len(fmt) > 1 else None
        return A.WriteItem(e, width, prec, self._sp())

    def hand_stmt(self, op, hand, arm):
        return A.Hand(A.HandOp(str(op).upper()), hand, arm[1] if arm else None, self._sp())

    def open_file(self, lun, args, *rest):
        withs = next((r for r in rest if isinstance(r, tuple)), ())
        return A.OpenFile(lun, tuple(args), withs, self._sp())

    def close_file(self, lun):
        return A.CloseFile(lun, self._sp())

    def pulse_stmt(self, target, ms):
        return A.Pulse(target, ms, self._sp())

    def _cond(self, op, refs):
        return A.CondStmt(op, tuple(r[0] for r in refs), self._sp())

    def enable_cond(self, refs):
        return self._cond(A.CondOp.ENABLE, refs)

    def disable_cond(self, refs):
        return self._cond(A.CondOp.DISABLE, refs)

    def purge_cond(self, refs):
        return self._cond(A.CondOp.PURGE, refs)

    def cond_ref_list(self, *refs):
        return list(refs)

    def cond_ref(self, e):
        return _Part((e,), self._sp())

    def cancel_motion(self, what, arm):
        op = A.ArmOp.CANCEL_ALL if str(what).upper() == "ALL" else A.ArmOp.CANCEL_CURRENT
        return A.ArmStmt(op, (arm[1],) if arm else (), self._sp())

    def _arm(self, op, arms):
        return A.ArmStmt(op, tuple(arms or ()), self._sp())

    def lock_stmt(self, arms):
        return self._arm(A.ArmOp.LOCK, arms)

    def unlock_stmt(self, arms):
        return self._arm(A.ArmOp.UNLOCK, arms)

    def resume_stmt(self, arms):
        return self._arm(A.ArmOp.RESUME, arms)

    def detach_stmt(self, arms):
        return self._arm(A.ArmOp.DETACH, arms)

    def attach_stmt(self, arms):
        return self._arm(A.ArmOp.ATTACH, arms)

    def hold_stmt(self):
        return A.ArmStmt(A.ArmOp.HOLD, (), self._sp())

    def arm_ref(self, exprs):
        return _Part(exprs, self._sp())

    def _prog(self, op, progs):
        return A.ProgStmt(op, tuple(str(p) for p in progs or ()), self._sp())

    def pause_stmt(self, progs):
        return self._prog(A.ProgOp.PAUSE, progs)

    def unpause_stmt(self, progs):
        return self._prog(A.ProgOp.UNPAUSE, progs)

    def activate_stmt(self, progs):
        return self._prog(A.ProgOp.ACTIVATE, progs)

    def deactivate_stmt(self, progs):
        return self._prog(A.ProgOp.DEACTIVATE, progs)

    def prog_list(self, *names):
        return list(names)  # tokens: their positions end the statement's span

    def if_stmt(self, cond, *rest):
        orelse = rest[-1][1] if rest and isinstance(rest[-1], tuple) else ()
        return A.If(cond, _stmts(rest), orelse, self._sp())

    def else_part(self, *stmts):
        return ("else", _stmts(stmts))

    select_else = else_part

    def select_stmt(self, e, *rest):
        cases = tuple(c for c in rest if isinstance(c, A.Case))
        orelse = rest[-1][1] if rest and isinstance(rest[-1], tuple) else None
        return A.Select(e, cases, orelse, self._sp())

    def case_clause(self, values, *stmts):
        return A.Case(tuple(values), _stmts(stmts), self._sp())

    def for_stmt(self, var, start, direction, stop, *body):
        down = str(direction).upper() == "DOWNTO"
        return A.For(str(var), self._tsp(var), start, stop, down, _stmts(body), self._sp())

    def while_stmt(self, cond, *body):
        return A.While(cond, _stmts(body), self._sp())

    def repeat_stmt(self, *items):
        return A.Repeat(_stmts(items[:-1]), items[-1], self._sp())

    def condition_def(self, number, nodisable, *whens):
        return A.ConditionDef(number, nodisable is not None, tuple(whens), self._sp())

    def when_clause(self, event, *actions):
        kind, expr = event
        return A.When(kind, expr, _stmts(actions), self._sp())

    def when_bool(self, e):
        return (A.EventKind.BOOL, e)

    def when_at(self, point):
        return (A.EventKind.AT_START if str(point).upper() == "START" else A.EventKind.AT_END, None)

    def when_time(self, e, rel, point):
        after = str(rel).upper() == "AFTER"
        return (A.EventKind.TIME_AFTER_START if after else A.EventKind.TIME_BEFORE_END, e)

    def when_distance(self, e, rel, point):
        after = str(rel).upper() == "AFTER"
        return (A.EventKind.DISTANCE_AFTER_START if after else A.EventKind.DISTANCE_BEFORE_END, e)

    def when_other(self, *_):
        return (A.EventKind.OTHER, None)

    # ---------------------------------------------------------------- motion
    def move_stmt(self, kw, arm, body, withs):
        fly = str(kw).upper() == "MOVEFLY"
        arm_expr = arm[1] if arm else None
        return A.Move(fly=fly, arm=arm_expr, withs=withs, span=self._sp(), **body)

    def _body(self, kind, interp, target, advance, via=None, by=None, frame=None, rng=None):
        body = _Body(
            kind=kind, interp=str(interp).upper() if interp is not None else None, target=target,
            via=via, by=by, frame=frame, path_range=rng, advance=advance is not None,
        )
        body.span = self._sp()
        return body

    def move_to(self, interp, target, via, advance):
        return self._body(A.MoveKind.TO, interp, target, advance, via=via[1] if via else None)

    def move_away(self, interp, d, advance):
        return self._body(A.MoveKind.AWAY, interp, d, advance)

    def move_near(self, interp, target, by, advance):
        return self._body(A.MoveKind.NEAR, interp, target, advance, by=by)

    def move_relative(self, interp, vec, frame, advance):
        return self._body(A.MoveKind.RELATIVE, interp, vec, advance, frame=str(frame).upper())

    def move_along(self, path, rng, advance):
        return self._body(A.MoveKind.ALONG, None, path, advance, rng=rng)

    def via(self, e):
        return ("via", e)

    def path_range(self, a, b):
        return (a, b)

    def move_tail(self, *items):
        return items[0] if items else ()

    def with_items(self, *items):
        return tuple(items)

    def with_assign(self, target, value):
        return A.WithAssign(target, value, self._sp())

    def with_cond(self, ref):
        return A.WithCond(ref[0], self._sp())

    # ---------------------------------------------------------------- expressions
    def rel(self, a, op, b):
        return A.Binary(str(op), a, b, self._sp())

    def rel_eq(self, a, b):
        return A.Binary("=", a, b, self._sp())

    def binop(self, a, op, b):
        return A.Binary(str(op).upper(), a, b, self._sp())

    def not_op(self, e):
        return A.Unary("NOT", e, self._sp())

    def neg(self, e):
        if isinstance(e, A.IntLit | A.RealLit):  # fold so that -2147483648 is representable
            return type(e)(-e.value, self._sp())
        return A.Unary("-", e, self._sp())

    def pos_op(self, e):
        return A.Unary("+", e, self._sp())

    def edge(self, target, tok):
        return A.Edge(target, str(tok) == "+", self._sp())

    def int_lit(self, tok):
        text = str(tok).lower()
        if text.startswith("0x"):
            value = int(text[2:], 16)
        elif text.startswith("0b"):
            value = int(text[2:], 2)
        elif text.startswith("0o"):
            value = int(text[2:], 8)
        else:
            value = int(text)
        if value > INT32_MAX + 1:
            raise PdlSyntaxError(f"integer literal {tok} does not fit in 32 bits", self._tsp(tok))
        return A.IntLit(value, self._tsp(tok))

    def real_lit(self, tok):
        return A.RealLit(float(str(tok)), self._tsp(tok))

    def str_lit(self, tok):
        return A.StrLit(_unescape(str(tok)[1:-1]), self._tsp(tok))

    def paren(self, e):
        return A.Paren(e, self._sp())

    def jnt_lit(self, items):
        return A.JntLit(tuple(items), self._sp())

    def call_expr(self, name, args):
        return A.Call(str(name), tuple(args or ()), self._sp())

    def name_ref(self, tok):
        return A.Name(str(tok), self._tsp(tok))

    def sysvar_ref(self, tok):
        return A.SysVar(str(tok).upper(), self._tsp(tok))

    def index(self, base, exprs):
        return A.Index(base, tuple(exprs), self._sp())

    def field(self, base, tok):
        return A.Field(base, str(tok).upper(), self._sp())

    def arg_list(self, *items):
        return list(items)

    expr_list = arg_list


_TOKEN_WORDS = {
    "_NL": "end of line", "$END": "end of file", "NAME": "name", "SYSVAR": "system variable",
    "INT": "integer", "REAL": "real", "STRING": "string", "_COMMA": "','",
}


def _describe(tok: Token) -> str:
    if tok.type == "$END":
        return "end of file"
    if tok.type == "_NL":
        return "end of line"
    return repr(str(tok))


def _expected(names) -> str:
    words = sorted({_TOKEN_WORDS.get(n, n.strip("_").upper()) for n in names})
    if not words or len(words) > 4:
        return ""
    return " (expected " + ", ".join(words) + ")"


def parse(source: str | bytes, file: str = "<string>") -> A.Program:
    """Parse PDL2 text (``bytes`` are decoded as Latin-1) into a :class:`~interpreter.ast.Program`.

    Raises :class:`~interpreter.errors.PdlSyntaxError` with the span of the offending token.
    """
    text = source.decode("latin-1") if isinstance(source, bytes) else source
    return _parse(text, file, "start")


def parse_statement(text: str, file: str = "<pendant>") -> A.Stmt:
    """Parse one PDL2 statement (e.g. typed on the pendant); spans refer to ``text``.

    Raises :class:`~interpreter.errors.PdlSyntaxError`.
    """
    if not text.strip():
        raise PdlSyntaxError("empty statement", Span(file, 1, 1, 1, 2))
    return _parse(text.rstrip("\r\n") + "\n", file, "statement")


_LOCK = threading.Lock()  # one builder per engine: parses are serialized (threads, pendant)


def _parse(text: str, file: str, start: str):
    with _LOCK:
        return _parse_locked(text, file, start)


def _parse_locked(text: str, file: str, start: str):
    engine = _lark()
    builder = engine.builder
    builder.file = file
    # The parse allocates many small objects and no reference cycles: pausing the cyclic
    # garbage collector saves about a quarter of the time (it is restored right after).
    gc_was_on = gc.isenabled()
    gc.disable()
    try:
        return engine.parse(text, start)
    except UnexpectedInput as exc:
        raise _syntax_error(exc, text, file) from None
    except RecursionError:
        raise PdlSyntaxError("program nests too deeply", Span(file, 1, 1, 1, 2)) from None
    finally:
        builder._raw = []
        if gc_was_on:
            gc.enable()


def _syntax_error(exc: UnexpectedInput, text: str, file: str) -> PdlSyntaxError:
    line = getattr(exc, "line", 1) or 1
    col = getattr(exc, "column", 1) or 1
    if isinstance(exc, UnexpectedCharacters):
        ch = text[exc.pos_in_stream] if 0 <= exc.pos_in_stream < len(text) else "?"
        return PdlSyntaxError(f"unexpected character {ch!r}", Span(file, line, col, line, col + 1))
    if isinstance(exc, UnexpectedEOF):
        lines = text.splitlines() or [""]
        n = len(lines)
        return PdlSyntaxError("unexpected end of file", Span(file, n, len(lines[-1]) + 1, n, 0))
    tok = exc.token
    if tok.type == "$END":
        lines = text.splitlines() or [""]
        n = len(lines)
        span = Span(file, n, len(lines[-1]) + 1, n, 0)
        return PdlSyntaxError("unexpected end of file" + _expected(exc.expected), span)
    if tok.type == "_NL" and tok.line is not None:
        # A line break token starts where the previous line ends: point at that end.
        end_col = tok.column
        span = Span(file, tok.line, tok.column, tok.line, end_col + 1)
    else:
        span = Span(file, tok.line, tok.column, tok.end_line or tok.line,
                    tok.end_column or tok.column + 1)
    return PdlSyntaxError(f"unexpected {_describe(tok)}" + _expected(exc.expected), span)
