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

import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from vrc.interpreter import ast as A
from vrc.interpreter import spin
from vrc.interpreter.compile_base import _SLICE_YIELD
from vrc.interpreter.errors import PdlRuntimeError, Span
from vrc.interpreter.immediate import StatementHandle
from vrc.interpreter.ports import ArmPort, DevicePort, IoPort
from vrc.interpreter.sysvars import PROGRAM_SYSVARS, SYSVARS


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
        #: this program's own system variables ($ERROR, $FL_STS, $DV_STS, ...)
        self.sv: dict[str, object] = {k: SYSVARS[k].default for k in PROGRAM_SYSVARS}
        #: error numbers trapped by ERR_TRAP_ON (they set $ERROR instead of stopping)
        self.traps: set[int] = set()
        #: source line of the statement being executed or waited at (0: none)
        self.line = 0
        #: single-step mode: at most one statement per Runtime.step
        self.stepping = runtime.single_step.get(self.name.upper(), False)
        self.step_taken = False
        #: (Spin, frame, stack depth) while a fused busy loop is parked at its slice's end
        #: (compile_loops sets it when it yields, clears it when it resumes; interpreter/spin.py)
        self.spin = None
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

    def __init__(self, arm: ArmPort, io: IoPort, *, seed: int = 0, budget: int = 100_000,
                 devices: DevicePort | None = None):
        self.arm = arm
        self.io = io
        #: files and sockets (None: OPEN FILE, SYS_CALL('ML') ... are "not supported")
        self.devices = devices
        #: open logical units: LUN number -> Lun (interpreter.lun)
        self.luns: dict = {}
        #: the controller's state bits read as $SYS_STATE (the control unit keeps it current)
        self.sys_state = 0
        #: errors raised or posted, for WHEN ERRORNUM / ERRORCLASS: (seq, number, class, prog)
        self.error_log: list[tuple[int, int, int, str]] = []
        self.error_seq = 0
        #: source text of every loaded program by file name (for rendering errors)
        self.sources: dict[str, str] = {}
        #: called with each program error that does not stop the whole run (rendered later)
        self.on_error: Callable[[PdlRuntimeError], None] | None = None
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
        #: where the source of an IMPORTed program not in the UD: folder is looked for:
        #: name -> (file, text) or None (set by the control unit: the main program's folder)
        self.find_source: Callable[[str], tuple[str, str] | None] | None = None
        self._importing: set[str] = set()  # programs whose IMPORTs are being loaded (cycles)
        self.cancel_count = 0  # CANCEL statements executed (a segment wait ends on one)

    # ---------------------------------------------------------------- programs
    def load(self, program: A.Program) -> None:
        """Compile a parsed program and make it available to ACTIVATE."""
        from vrc.interpreter.compiler import compile_program

        self._load_imports(program)
        self.compiled[program.name.upper()] = compile_program(program, self)

    def _load_imports(self, program: A.Program) -> None:
        """Load the programs of ``program``'s ``IMPORT 'x'`` clauses that are not loaded yet,
        from ``x.pdl`` in the UD: folder or beside the main program (as the controller loads
        an importing program's imports with it); one that is found nowhere stays absent (the
        names it would provide fail when reached). A check error in it fails at the IMPORT."""
        key = program.name.upper()
        self._importing.add(key)
        try:
            for imp in program.import_decls:
                name = imp.name.upper()
                if name in self.compiled or name in self._importing:
                    continue
                found = self._import_source(imp.name)
                if found is not None:
                    self.load_source(found[1], found[0], imp.span)
        finally:
            self._importing.discard(key)

    def _import_source(self, name: str) -> tuple[str, str] | None:
        if self.devices is not None:
            from vrc.interpreter.ports import DeviceError

            try:
                return self.devices.program_source(f"UD:{name}.pdl")
            except DeviceError:
                pass
        return self.find_source(name) if self.find_source is not None else None

    def activate(self, name: str, span: Span | None = None) -> None:
        """Start a loaded program (ACTIVATE)."""
        key = name.upper()
        if key not in self.compiled and self.devices is not None:
            self._load_from_ud(name, span)  # name.pdl in the UD: folder, as if loaded first
        if key not in self.compiled:
            raise PdlRuntimeError(f"program {name} is not loaded", span or _nospan())
        if key in self.running and not self.running[key].done:
            return
        self.running[key] = ProgramRun(self, self.compiled[key])

    def deactivate(self, name: str) -> None:
        """Stop a program (DEACTIVATE); the files and sockets it opened are closed."""
        self.running.pop(name.upper(), None)
        from vrc.interpreter.lun import close_luns_of

        close_luns_of(self, name.upper())

    def _load_from_ud(self, name: str, span: Span | None) -> None:
        from vrc.interpreter.ports import DeviceError

        try:
            file, text = self.devices.program_source(f"UD:{name}.pdl")
        except DeviceError:
            return  # not there either: "not loaded"
        self.load_source(text, file, span)

    def load_source(self, text: str, file: str, span: Span | None = None) -> str:
        """Parse, check and load a program from source text; returns its name.

        Check errors become a :class:`PdlRuntimeError` at ``span`` that quotes the first
        rendered diagnostic (the loading statement fails, the loaded file is named).
        """
        from vrc.interpreter.api import check_source
        from vrc.interpreter.errors import Severity, render

        program, diagnostics = check_source(text, file, tuple(self.compiled))
        errors = [d for d in diagnostics if d.severity is Severity.ERROR]
        if errors or program is None:
            first = render((errors or diagnostics)[0], text).splitlines()[0]
            raise PdlRuntimeError(f"cannot load {file}: {first}", span or _nospan())
        self.sources[file] = text
        self.load(program)
        return program.name

    def record_error(self, number: int, program: str) -> None:
        """Note an error (raised, trapped or posted) for WHEN ERRORNUM / ERRORCLASS and
        $THRD_ERROR of the program."""
        from vrc.interpreter.device_codes import error_class

        self.error_seq += 1
        self.error_log.append((self.error_seq, int(number), int(error_class(number)), program))
        del self.error_log[:-64]  # only recent errors can still fire a condition
        run = self.running.get(program.upper())
        if run is not None:
            run.sv["$THRD_ERROR"] = int(number)

    def error_seen(self, cursor: list, number: int | None = None, errclass: int | None = None,
                   by: tuple[str, ...] = ()) -> bool:
        """True when an error matching ``number`` / ``errclass`` (None: any; class 0 = all)
        raised in one of the programs ``by`` (empty or ``ANY``: any) was recorded since the
        last call with this ``cursor`` (a one-element list the caller keeps, [None] at first:
        only errors after the first call count)."""
        last = cursor[0]
        cursor[0] = self.error_seq
        if last is None or last == self.error_seq:
            return False
        progs = {p.upper() for p in by} - {"ANY"}
        for seq, num, cls, prog in reversed(self.error_log):
            if seq <= last:
                break
            if number is not None and num != number:
                continue
            if errclass not in (None, 0) and cls != errclass:
                continue
            if progs and prog.upper() not in progs:
                continue
            return True
        return False

    def dynamic_sysvar(self, name: str, run, span: Span):
        """Value of a system variable computed from the controller's state (DYNAMIC_SYSVARS)."""
        from vrc.interpreter.dynamic import dynamic_value

        return dynamic_value(self, name, run, span)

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

    def quiet_until(self) -> float | None:
        """The earliest virtual time [s] at which a :meth:`step` can do anything, if every
        program waits on something whose time is known; ``math.inf`` when only the outside world
        (motion end, hand, input change) can wake them; None when the next step may act
        (a program runs or polls, a condition is enabled, a statement typed on the pendant,
        or a wait is already satisfied). Waits are side-effect free predicates: asking them
        here changes nothing.

        The control unit of ``--fidelity ideal`` skips the ticks before that time: stepping
        the runtime at them would change nothing.
        """
        return self._quiet(None)

    def spin_until(self, coming: Callable[[], tuple[Sequence[float], float] | None]
                   ) -> float | None:
        """:meth:`quiet_until` where programs spin in fused busy loops (:mod:`interpreter.spin`):
        such a program does not make it None but is quiet until the first coming tick at which
        its loop may do anything else than count. ``coming()`` (called only when it matters)
        gives the times [s] of the coming interpolation ticks, the next first, and the time [s]
        up to which that list is complete (a look-ahead's end, the answer when every loop stays
        quiet through the list), or None when they are not known ahead. None when no program
        spins, as :meth:`quiet_until` would be, or the ticks are not known (or ``spin.SKIP`` is
        off). The ticks before the answer are skipped with :meth:`skip_ticks`."""
        if not spin.SKIP:
            return None
        return self._quiet(coming)

    def _quiet(self, coming) -> float | None:
        if self.immediates:
            return None
        wake = min((p[0] for p in self.pulses), default=math.inf)
        spins = []
        for run in self.running.values():
            if run.done:
                continue
            if any(c.enabled for c in run.conditions.values()):
                return None  # WHEN conditions sample state on every tick
            if run.paused or not run.stack:
                if coming is not None and not run.stack and not run.paused:
                    return None  # (it ends at the next step: the others' share changes)
                continue
            wait = run.stack[-1][1]
            at = getattr(wait, "wake_at", None)
            if at is None:  # runnable, a time slice used up, or a wait polled every tick
                at_spin = spin.parked(run) if coming is not None else None
                if at_spin is None:
                    return None
                spins.append(at_spin)
                continue
            try:
                if wait():  # the world changed since the last step: it wakes at the next
                    return None
            except Exception:  # the next step reports it
                return None
            wake = min(wake, at)
        if coming is None:
            return wake
        if not spins:
            return None
        ahead = coming()
        if ahead is None:
            return None
        times, end = ahead
        share = self._share()
        for loop, fr in spins:
            n = loop.quiet_ticks(fr, share, times)
            wake = min(wake, times[n] if n < len(times) else end)
        return wake

    def skip_ticks(self, times: Sequence[float]) -> int:
        """Apply the interpolation ticks at ``times`` [s] (ascending) that the control unit ran
        the servo through without stepping: all before the time :meth:`quiet_until` or
        :meth:`spin_until` said, so the programs only wait or spin through them. A spinning
        loop's counters advance by the ticks' iterations at once (:meth:`Spin.advance`) and the
        clock is left at the last tick. Returns how many ticks were applied: fewer when a loop
        turns out not quiet at one (ticks at other times than the look-ahead's: not expected),
        which the caller then steps as usual."""
        if not times:
            return 0
        spins = []
        for run in self.running.values():
            if run.done or run.paused:
                continue
            at_spin = spin.parked(run)
            if at_spin is not None:
                spins.append((run, *at_spin))
        quiet = len(times)
        if spins:
            share = self._share()
            quiet = min(loop.quiet_ticks(fr, share, times) for _run, loop, fr in spins)
            for run, loop, fr in spins:
                loop.advance(fr, share, quiet)
                if quiet:
                    run.step_taken = False  # (as each step that resumes it leaves it)
        if quiet:
            self.now = times[quiet - 1]
        return quiet

    def _share(self) -> int:
        """Loop iterations per step of each running program: its equal part of ``budget``."""
        runs = [run for run in self.running.values() if not run.done]
        return max(1, self.budget // max(1, sum(not r.paused for r in runs)))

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
        share = self._share()
        for run in runs:
            if run.done:  # ended by another program during this step
                continue
            try:
                self._scan(run)
                if not run.paused:
                    run.run(share)
            except Exception as exc:
                if not isinstance(exc, PdlRuntimeError):
                    exc = _internal_error(run, exc)
                run.done = True
                run.error = exc
                run.stack.clear()
                self.errors.append(exc)
                self.record_error(getattr(exc, "number", None) or 36864, run.name)
                if self.on_error is not None and not self.idle:
                    self.on_error(exc)  # reported; the other programs go on
                else:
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
        if not run.conditions:  # (the common case, every step: nothing to scan)
            return
        from vrc.interpreter.compile_cond import scan_condition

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


def _internal_error(run: ProgramRun, exc: Exception) -> PdlRuntimeError:
    """An unexpected Python exception while running a program (a vrc bug, or a value no check
    anticipated): it stops that program at its current line like any run-time error, so the
    other programs, the motion and the peers go on, and no traceback is printed."""
    node = run.compiled.node
    file = getattr(getattr(node, "span", None), "file", "<program>")
    line = max(run.line, 1)
    return PdlRuntimeError(f"internal error in vrc: {type(exc).__name__}: {exc}",
                           Span(file, line, 1, line, 2))
