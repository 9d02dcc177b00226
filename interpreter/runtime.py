"""The stepped PDL2 runtime: programs compiled to Python closures, run on a virtual clock.

``rt = Runtime(arm, io)``; ``rt.load(program)`` (an AST from :func:`interpreter.parser.parse`);
``rt.activate(name)``; then ``rt.step(now)`` repeatedly with the virtual time in seconds. Each
step scans the condition handlers of every active program, then runs each program until a
statement must wait (MOVE not terminated, WAIT FOR false, DELAY running, hand actuating,
semaphore). No threads, no sleeping.

Compilation (:mod:`interpreter.compiler`) turns every expression into a closure and every
statement block into a generator function; waiting statements yield a predicate the scheduler
polls.

Hooks for the control unit and the pendant: :meth:`Runtime.current_line` (the line a program
executes or waits at, read every bus cycle), :meth:`Runtime.set_single_step` (one statement
per step) and :meth:`Runtime.execute_statement` (a typed statement run in a program's
context). Variable files: :mod:`interpreter.varfile`.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field

from vrc.interpreter import ast as A
from vrc.interpreter.compiler import _SLICE_YIELD
from vrc.interpreter.errors import PdlRuntimeError, Span
from vrc.interpreter.immediate import StatementHandle
from vrc.interpreter.ports import ArmPort, IoPort
from vrc.interpreter.sysvars import SYSVARS


@dataclass
class CondState:
    """A defined condition handler of a program."""

    number: int
    nodisable: bool
    whens: list  # [(EventKind, evaluator | value fn, actions fn, span)]
    frame: object
    edges: list  # edge cells to reset on enable
    enabled: bool = False
    prev: dict = field(default_factory=dict)
    motion_id: int | None = None
    motion_start: bool = False


class ProgramRun:
    """An active program: its generator stack (interrupts on top) and its conditions."""

    def __init__(self, runtime: Runtime, compiled, main=None, conditions: dict | None = None):
        """``main(frame)`` is the generator to run (default: the program's main body);
        ``conditions`` a condition table to share (default: a new one)."""
        self.rt = runtime
        self.compiled = compiled
        self.name = compiled.name
        self.paused = False
        self.done = False
        self.error: PdlRuntimeError | None = None
        self.conditions: dict[int, CondState] = {} if conditions is None else conditions
        self.stack: list[list] = []  # [generator, wait predicate or None]
        #: source line of the statement being executed or waited at (0: none)
        self.line = 0
        #: single-step mode: at most one statement per Runtime.step
        self.stepping = runtime.single_step.get(self.name.upper(), False)
        self.step_taken = False
        self.top_frame = compiled.new_top_frame(self)
        self.stack.append([(main or compiled.main)(self.top_frame), None])

    def interrupt(self, gen) -> None:
        """Run a routine called from a condition action before the interrupted statement."""
        self.stack.append([gen, None, self.line])  # the line to show again when it returns

    def run(self, budget: int) -> None:
        """Run until a statement waits, the program ends or the time slice is used up.

        In single-step mode the slice also ends before a second statement would start; a
        statement that waited and now completes counts as this step's statement.
        """
        rt = self.rt
        self.step_taken = False
        rt.slice_left = budget  # one slice per step, however often the program waits in it
        while self.stack:
            entry = self.stack[-1]
            wait = entry[1]
            if wait is not None:
                if not wait():
                    return
                entry[1] = None
                self.step_taken = True
            try:
                entry[1] = next(entry[0])
            except StopIteration:
                done = self.stack.pop()
                if len(done) > 2:  # an interrupt routine ended: back at the interrupted line
                    self.line = done[2]
                continue
            if entry[1] is _SLICE:
                entry[1] = None
                return
        self.done = True
        self.line = 0


_SLICE = _SLICE_YIELD  # the predicate yielded when a time slice is used up (always satisfied)


class Runtime:
    """Runs loaded PDL2 programs against an arm port and an I/O port on a virtual clock.

    ``budget``: loop iterations (every back edge of WHILE, FOR, REPEAT, CYCLE, GOTO) that all
    running programs together may execute per :meth:`step`, shared equally; a program that uses
    up its part resumes at the next step. The control unit sets it from the controller's
    interpreter speed (``controller/interpreter_time.py``).
    """

    def __init__(self, arm: ArmPort, io: IoPort, *, seed: int = 0, budget: int = 100_000):
        self.arm = arm
        self.io = io
        self.now = 0.0
        self.budget = budget
        self.slice_left = budget
        self.rng = random.Random(seed)
        self.sysvars: dict[str, object] = {k: s.default for k, s in SYSVARS.items()}
        self.timers: dict[int, float] = {}
        self.pulses: list[tuple[float, str, int]] = []
        self.exported: dict[tuple[str, str], object] = {}  # (owner, NAME) -> Cell
        self.compiled: dict[str, object] = {}
        self.running: dict[str, ProgramRun] = {}
        self.console: list[str] = []  # text written to LUN_CRT
        self.pendant: list[str] = []  # text written to LUN_TP
        self.errors: list[PdlRuntimeError] = []
        self.on_write: Callable[[int, str], None] | None = None
        #: called with the program name each time a CYCLE iteration starts (the first included)
        self.on_cycle: Callable[[str], None] | None = None
        self.single_step: dict[str, bool] = {}  # upper-case program name -> on
        self.immediates: list[StatementHandle] = []  # statements typed on the pendant

    # ---------------------------------------------------------------- programs
    def load(self, program: A.Program) -> None:
        """Compile a parsed program and make it available to ACTIVATE."""
        from vrc.interpreter.compiler import compile_program

        self.compiled[program.name.upper()] = compile_program(program, self)

    def activate(self, name: str, span: Span | None = None) -> None:
        """Start a loaded program (ACTIVATE)."""
        key = name.upper()
        if key not in self.compiled:
            raise PdlRuntimeError(f"program {name} is not loaded", span or _nospan())
        if key in self.running and not self.running[key].done:
            return
        self.running[key] = ProgramRun(self, self.compiled[key])

    def deactivate(self, name: str) -> None:
        self.running.pop(name.upper(), None)

    def set_paused(self, name: str, paused: bool) -> None:
        run = self.running.get(name.upper())
        if run is not None:
            run.paused = paused

    def is_active(self, name: str) -> bool:
        run = self.running.get(name.upper())
        return run is not None and not run.done

    def current_line(self, name: str | None = None) -> int:
        """Source line of the statement program ``name`` executes or waits at (0: none).

        With ``name`` None: the first active program (in activation order). Cheap enough to be
        read every bus cycle (two dictionary look-ups).
        """
        if name is None:
            for run in self.running.values():
                if not run.done:
                    return run.line
            return 0
        run = self.running.get(name.upper())
        return run.line if run is not None and not run.done else 0

    def set_single_step(self, name: str, on: bool) -> None:
        """Single-step mode for program ``name``: each :meth:`step` then executes at most one
        of its statements (a waiting statement still waits; its completion is that step's
        statement). Applies at once to a running program and to later activations."""
        key = name.upper()
        self.single_step[key] = bool(on)
        run = self.running.get(key)
        if run is not None:
            run.stepping = bool(on)

    def execute_statement(self, text: str, program_name: str) -> StatementHandle:
        """Run one typed PDL2 statement in the context of loaded program ``program_name``.

        The statement is parsed (file ``<pendant>``) and checked with the program's
        declarations visible, then runs over the following :meth:`step` calls until done
        (it may wait, e.g. a MOVE). Never raises for bad input: a syntax, check or run-time
        error ends the handle with ``error`` set (render it with ``handle.render()``); such
        errors are not re-raised by :meth:`step`.
        """
        from vrc.interpreter.immediate import start_statement

        handle = start_statement(self, text, program_name)
        if not handle.done:
            self.immediates.append(handle)
        return handle

    @property
    def idle(self) -> bool:
        """True when no program is left running."""
        return all(r.done for r in self.running.values())

    # ---------------------------------------------------------------- stepping
    def step(self, now: float) -> None:
        """Advance to virtual time ``now`` (s): scan conditions, then run every program.

        A run-time error stops the program it occurred in; it is re-raised after the step
        (and kept in :attr:`errors`).
        """
        self.now = now
        self._pulses()
        failed: PdlRuntimeError | None = None
        runs = [run for run in self.running.values() if not run.done]
        # The interpreter's time per step is shared: each running program gets its part of
        # the budget (loop iterations per step, see ``budget``), so a busy program cannot
        # slow the step down however many programs poll.
        share = max(1, self.budget // max(1, sum(not r.paused for r in runs)))
        for run in runs:
            if run.done:  # ended by another program during this step
                continue
            try:
                self._scan(run)
                if not run.paused:
                    run.run(share)
            except PdlRuntimeError as exc:
                run.done = True
                run.error = exc
                run.stack.clear()
                self.errors.append(exc)
                failed = failed or exc
        if self.immediates:
            self._run_immediates()
        if failed is not None:
            raise failed

    def _run_immediates(self) -> None:
        for handle in list(self.immediates):
            handle.advance()
            if handle.done:
                self.immediates.remove(handle)

    def write(self, lun: int, text: str) -> None:
        """Console output of WRITE (LUN_CRT) and pendant output (LUN_TP)."""
        (self.console if lun == 0 else self.pendant).append(text)
        if self.on_write is not None:
            self.on_write(lun, text)

    def pulse(self, port: str, index: int, ms: float) -> None:
        self.io.write(port, index, True)
        self.pulses.append((self.now + ms / 1000.0, port, index))

    def _pulses(self) -> None:
        if not self.pulses:
            return
        due = [p for p in self.pulses if p[0] <= self.now + 1e-12]
        self.pulses = [p for p in self.pulses if p[0] > self.now + 1e-12]
        for _, port, index in due:
            self.io.write(port, index, False)

    def _scan(self, run: ProgramRun) -> None:
        from vrc.interpreter.compiler import scan_condition

        line = run.line  # a function called by a WHEN expression does not move the program
        depth = len(run.stack)
        for cond in list(run.conditions.values()):
            if cond.enabled:
                scan_condition(self, run, cond)
        run.line = line
        for entry in run.stack[depth:]:  # interrupt routines return to the program's line
            entry[2] = line


def _nospan() -> Span:
    return Span("<runtime>", 0, 0, 0, 0)
