"""Statements typed on the teach pendant, run in the context of a loaded program.

:meth:`interpreter.runtime.Runtime.execute_statement` is the entry point; this module parses
the typed text as one statement (file ``<pendant>``), checks it against the program's
declarations (the program's AST with its body replaced by the statement, so that every check of
:mod:`interpreter.checker` applies), compiles it with the program's variables, routines and
constants visible, and runs it over successive ``Runtime.step`` calls.
"""

from __future__ import annotations

from dataclasses import replace

from vrc.interpreter.errors import (
    Diagnostic,
    PdlCheckError,
    PdlError,
    PdlRuntimeError,
    Severity,
    Span,
    render,
)

PENDANT_FILE = "<pendant>"


class StatementHandle:
    """A typed statement being run: poll ``done``; ``error`` holds the :class:`PdlError`.

    ``text`` is the typed statement, ``program`` the (upper-case) program whose context it
    runs in.
    """

    def __init__(self, text: str, program: str):
        self.text = text
        self.program = program
        self.done = False
        self.error: PdlError | None = None
        self._run = None

    def render(self) -> str:
        """The error rendered against the typed text (``<pendant>:1:col: error: ...``), or ''."""
        return render(self.error, self.text) if self.error is not None else ""

    def _fail(self, exc: PdlError) -> StatementHandle:
        self.error = exc
        self.done = True
        return self

    def advance(self) -> None:
        """Run the statement until it waits or ends (called by ``Runtime.step``)."""
        run = self._run
        if self.done or run is None:
            return
        try:
            run.run(run.rt.budget)
        except PdlRuntimeError as exc:
            run.stack.clear()
            self._fail(exc)
            return
        if run.done:
            self.done = True

    def __repr__(self) -> str:
        state = "error" if self.error else ("done" if self.done else "running")
        return f"StatementHandle({self.text!r}, {self.program}, {state})"


def start_statement(rt, text: str, program_name: str) -> StatementHandle:
    """Parse, check and compile ``text`` for ``rt`` (see ``Runtime.execute_statement``)."""
    from vrc.interpreter.checker import check
    from vrc.interpreter.compile_base import _ExitCycle, _Return, _Scope
    from vrc.interpreter.compiler import _Compiler
    from vrc.interpreter.parser import parse_statement
    from vrc.interpreter.runtime import ProgramRun

    key = program_name.upper()
    handle = StatementHandle(text, key)
    cp = rt.compiled.get(key)
    if cp is None:
        return handle._fail(PdlRuntimeError(f"program {program_name} is not loaded",
                                            Span(PENDANT_FILE, 1, 1, 1, max(len(text), 1) + 1)))
    try:
        stmt = parse_statement(text, PENDANT_FILE)
    except PdlError as exc:
        return handle._fail(exc)
    context = replace(cp.node, body=(stmt,), begin_cycle=False)
    diags = [d for d in check(context, None, frozenset(rt.compiled))
             if d.span.file == PENDANT_FILE]
    errors: list[Diagnostic] = [d for d in diags if d.severity is Severity.ERROR]
    if errors:
        return handle._fail(PdlCheckError(errors))
    try:
        waits, body = _Compiler(cp, rt).block((stmt,), _Scope(None))
    except PdlError as exc:
        return handle._fail(exc)

    def main(fr):
        try:
            if waits:
                yield from body(fr)
            else:
                body(fr)
        except (_Return, _ExitCycle):  # RETURN / EXIT CYCLE typed alone: nothing more to do
            return

    active = rt.running.get(key)
    # Conditions defined or enabled by the typed statement are those of the running program.
    run = ProgramRun(rt, cp, main=main, conditions=active.conditions if active else None)
    run.stepping = False  # the program's single-step mode does not apply to typed statements
    if active is not None:  # $LIN_SPD, $ERROR ... typed on the pendant are the program's
        run.sv = active.sv
    handle._run = run
    return handle
