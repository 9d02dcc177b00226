"""Teach-pendant commands over a :class:`controller.unit.ControlUnit`.

The session is independent of the terminal: :meth:`PendantSession.execute` takes one command
line and returns text to show. Time advances only through :meth:`PendantSession.advance`
(the real-time front end calls it from its clock; scripted sessions advance in virtual time
inside blocking commands such as ``jog`` or ``wait``), so scripted sessions are deterministic.

Commands (``help`` lists them)::

    drives on|off            status                 ovr PCT
    jog J<n> +|-[STEP]       jog X|Y|Z|RX|RY|RZ +|-[STEP]    frame base|tool    step DEG|MM
    teach NAME               run [FILE.pdl]         step        hold     start     reset
    estop
    io                       io $DIN[n] on|off      wait SECONDS | wait end | wait cycles N
    record start NAME [S]    record stop            play FILE.pdl
    load FILE.pdl            activate NAME          (more programs beside the first)
    <any PDL2 statement>     e.g.  MOVE LINEAR TO home     $DOUT[3] := ON
"""

from __future__ import annotations

import math
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from vrc.controller.errors import ControllerError
from vrc.controller.io_scenario import parse_signal
from vrc.controller.model.euler import matrix_to_zyz, zyz_to_matrix
from vrc.controller.motion import EntryState, Termination, TermType
from vrc.controller.unit import ControlUnit, RunOptions, UnitState
from vrc.planner.cartesian import plan_cartesian
from vrc.planner.errors import PlannerError
from vrc.planner.joint import plan_ptp
from vrc.planner.request import Interpolation, Move
from vrc.planner.segment import JointState

__all__ = ["COMMANDS", "PendantError", "PendantSession"]

COMMANDS = ("drives", "status", "ovr", "jog", "frame", "step", "teach", "run", "hold", "start",
            "reset", "estop", "io", "wait", "record", "play", "load", "activate", "help", "quit",
            "exit")

_AXES = {"X": 0, "Y": 1, "Z": 2, "RX": 3, "RY": 4, "RZ": 5}


class PendantError(ControllerError):
    """A pendant command that cannot be carried out (shown to the user, session goes on)."""


@dataclass
class _Recording:
    name: str
    interval: float
    samples: list[np.ndarray] = field(default_factory=list)
    next_at: float = 0.0


class PendantSession:
    """Pendant commands on a control unit.

    Args:
        robot: robot name or file; control: servo law; program: optional program to load
        (its variable file ``NAME.var`` beside it is loaded and written by ``teach``).
        io_file: optional I/O scenario.
    """

    def __init__(self, robot: str = "puma560", control: str = "decentralized",
                 program: Path | None = None, io_file: Path | None = None):
        self.output: list[str] = []
        self.unit = ControlUnit(RunOptions(robot=robot, control=control, io_file=io_file),
                                write=self._console)
        self.program_path: Path | None = program
        self.frame = "base"
        self.joint_step = 5.0  # degrees
        self.cart_step = 10.0  # mm (and degrees for rotations)
        self.recording: _Recording | None = None
        self.pending: list = []  # typed statements still running
        self.single_step = False
        if program is not None:
            self._load(program)

    # -- plumbing -------------------------------------------------------------------------------
    def _console(self, text: str) -> None:
        self.output.append(text)

    def _load(self, program: Path) -> None:
        if not program.is_file():
            raise PendantError(f"{program}: no such program")
        var = program.with_suffix(".var")
        self.unit.load(program, var if var.is_file() else None)
        self.program_path = program

    def close(self) -> None:
        """Release the controller's buses."""
        self.unit.close()

    @property
    def robot(self):
        return self.unit.robot

    def advance(self, seconds: float) -> None:
        """Run the controller for ``seconds`` of virtual time."""
        unit = self.unit
        end = unit.time + seconds
        while unit.time < end - 1e-12:
            self._cycle()

    def _cycle(self) -> None:
        unit = self.unit
        if unit.state is UnitState.DRIVES_OFF:
            unit.time += unit.cycle_s  # the clock runs, nothing moves
            return
        unit.step_cycle()
        rec = self.recording
        if rec is not None and unit.time >= rec.next_at:
            rec.samples.append(unit.q.copy())
            rec.next_at = unit.time + rec.interval

    def _run_until(self, done, limit: float, what: str) -> None:
        unit = self.unit
        end = unit.time + limit
        while not done():
            if unit.time >= end:
                raise PendantError(f"{what}: not finished after {limit:g} s")
            if unit.state in (UnitState.ERROR, UnitState.ESTOP):
                raise PendantError(f"{what}: {self._error_text()}")
            self._cycle()

    def _error_text(self) -> str:
        unit = self.unit
        if unit.fault:
            return f"fault: {unit.fault}"
        if unit.error:
            return unit.render_error(unit.error)
        return "error"

    def _require_drives(self) -> None:
        if self.unit.state is UnitState.DRIVES_OFF:
            raise PendantError("drives are off (use 'drives on')")

    # -- status ---------------------------------------------------------------------------------
    def status_line(self) -> str:
        """Drives, mode, override, joints (deg), TCP pose (mm, deg), program state and line."""
        unit = self.unit
        q = np.degrees(unit.q)
        tcp = self.robot.fk(unit.q)
        a, e, r = matrix_to_zyz(tcp[:3, :3])
        drives = "OFF" if unit.state is UnitState.DRIVES_OFF else "ON"
        line = unit.runtime.current_line() if unit.runtime is not None else 0
        prog = unit.program_name or "-"
        return (f"drives {drives} | {unit.state.value} | ovr {unit._arm_ovr:g}% | frame "
                f"{self.frame} | t {unit.time:.2f}s | J " + " ".join(f"{v:7.2f}" for v in q)
                + f" | TCP {1e3 * tcp[0, 3]:.1f} {1e3 * tcp[1, 3]:.1f} {1e3 * tcp[2, 3]:.1f}"
                f" {a:.1f} {e:.1f} {r:.1f} | {prog}:{line}")

    # -- commands -------------------------------------------------------------------------------
    def execute(self, line: str) -> str:
        """Carry out one command line; returns the text to show (console output included)."""
        text = line.strip()
        if not text or text.startswith("--") or text.startswith("#"):
            return ""
        word = text.split()[0].lower()
        try:
            if word in COMMANDS:
                reply = getattr(self, f"_cmd_{word}")(text[len(word):].strip())
            else:
                reply = self._statement(text)
        except (ControllerError, PlannerError) as exc:
            reply = f"error: {exc}"
        out = "".join(self.output)
        self.output.clear()
        return out + (reply or "")

    def _cmd_help(self, rest: str) -> str:
        return __doc__.split("Commands (``help`` lists them)::")[1].rstrip() + "\n"

    def _cmd_quit(self, rest: str) -> str:
        return "bye\n"

    _cmd_exit = _cmd_quit

    def _cmd_status(self, rest: str) -> str:
        return self.status_line() + "\n"

    def _cmd_drives(self, rest: str) -> str:
        arg = rest.lower()
        if arg == "on":
            self.unit.drives_on()
            return "drives on\n"
        if arg == "off":
            self.unit.drives_off()
            return "drives off\n"
        raise PendantError("usage: drives on|off")

    def _cmd_ovr(self, rest: str) -> str:
        try:
            pct = float(rest)
        except ValueError:
            raise PendantError(f"usage: ovr PCT (1..100), got {rest!r}") from None
        if not 1 <= pct <= 100:
            raise PendantError(f"override must be within 1..100 %, got {pct:g}")
        self.unit.set_override(pct)
        return f"override {pct:g} %\n"

    def _cmd_frame(self, rest: str) -> str:
        if rest.lower() not in ("base", "tool"):
            raise PendantError("usage: frame base|tool")
        self.frame = rest.lower()
        return f"jog frame {self.frame}\n"

    def _cmd_step(self, rest: str) -> str:
        if rest:
            try:
                value = float(rest)
            except ValueError:
                raise PendantError(f"usage: step SIZE (deg for joints, mm for Cartesian), "
                                   f"or 'step' alone to execute one statement; got {rest!r}") \
                    from None
            if value <= 0:
                raise PendantError(f"step size must be positive, got {value:g}")
            self.joint_step = self.cart_step = value
            return f"jog step {value:g}\n"
        return self._single_statement()

    def _cmd_jog(self, rest: str) -> str:
        self._require_drives()
        m = re.fullmatch(r"(J\d+|X|Y|Z|RX|RY|RZ)\s*([+-])\s*(\d+(?:\.\d*)?)?", rest.upper())
        if m is None:
            raise PendantError("usage: jog J<n> +|-[STEP]  or  jog X|Y|Z|RX|RY|RZ +|-[STEP]")
        axis, sign, amount = m.group(1), 1.0 if m.group(2) == "+" else -1.0, m.group(3)
        queue = self.unit.queue
        start = queue.end_q
        if axis.startswith("J"):
            k = int(axis[1:]) - 1
            if not 0 <= k < self.robot.dof:
                raise PendantError(f"no joint {axis} (the arm has {self.robot.dof})")
            delta = math.radians(float(amount) if amount else self.joint_step) * sign
            target = start.copy()
            target[k] += delta
            seg = plan_ptp(self.robot, start, target)
        else:
            step = float(amount) if amount else self.cart_step
            pose = self.robot.fk(start)
            goal = pose.copy()
            k = _AXES[axis]
            if k < 3:
                d = np.zeros(3)
                d[k] = sign * step * 1e-3
                goal[:3, 3] += pose[:3, :3] @ d if self.frame == "tool" else d
            else:
                rot = _axis_rotation(k - 3, math.radians(sign * step))
                goal[:3, :3] = pose[:3, :3] @ rot if self.frame == "tool" else rot @ pose[:3, :3]
            move = Move(Interpolation.LINEAR, goal, lin_spd=0.25)
            seg = plan_cartesian(self.robot, move, JointState(start))
        mid = queue.submit(seg, None, Termination(TermType.JNT_COARSE, 0.0, 1.0))
        self._run_until(lambda: queue.entry(mid).state is EntryState.DONE, 30.0, "jog")
        return self.status_line() + "\n"

    def _cmd_teach(self, rest: str) -> str:
        name = rest.strip()
        if not re.fullmatch(r"[A-Za-z_]\w*", name):
            raise PendantError("usage: teach NAME")
        if self.unit.runtime is None or self.program_path is None:
            raise PendantError("teach needs a program: start the pendant with --program FILE")
        from vrc.interpreter.values import Position
        from vrc.interpreter.varfile import save_varfile, set_variable

        tcp = self.robot.fk(self.unit.q)
        a, e, r = matrix_to_zyz(tcp[:3, :3])
        pos = Position(float(1e3 * tcp[0, 3]), float(1e3 * tcp[1, 3]), float(1e3 * tcp[2, 3]),
                       float(a), float(e), float(r), self.robot.config_of(self.unit.q))
        set_variable(self.unit.runtime, self.unit.program_name, name, pos)
        path = self.program_path.with_suffix(".var")
        save_varfile(path, self.unit.runtime, self.unit.program_name)
        return (f"taught {name} = POS({pos.x:.2f}, {pos.y:.2f}, {pos.z:.2f}, {pos.a:.2f}, "
                f"{pos.e:.2f}, {pos.r:.2f}, '{pos.cnfg}') -> {path}\n")

    def _cmd_run(self, rest: str) -> str:
        self._require_drives()
        if rest:
            self._load(Path(rest))
        if self.unit.runtime is None:
            raise PendantError("no program loaded (run FILE.pdl, or --program FILE)")
        self.unit.start_program()
        return f"running {self.unit.program_name}\n"

    def _cmd_load(self, rest: str) -> str:
        """Load another program beside the running one (the first one loaded becomes the
        pendant's program)."""
        if not rest:
            raise PendantError("usage: load FILE.pdl")
        path = Path(rest)
        if self.unit.runtime is None or self.unit.program_name == "pendant":
            self._load(path)
            return f"loaded {self.unit.program_name}\n"
        from vrc.interpreter.api import read_source
        from vrc.interpreter.errors import PdlError

        try:
            text = read_source(path)
        except OSError as exc:
            raise PendantError(f"{path}: cannot read program: {exc.strerror}") from None
        try:
            name = self.unit.runtime.load_source(text, str(path))
        except PdlError as exc:
            raise PendantError(exc.message) from None
        return f"loaded {name}\n"

    def _cmd_activate(self, rest: str) -> str:
        """ACTIVATE a loaded program (it runs beside the others)."""
        name = rest.strip()
        if not re.fullmatch(r"[A-Za-z_]\w*", name):
            raise PendantError("usage: activate NAME")
        self._require_drives()
        if self.unit.runtime is None:
            raise PendantError("no program loaded (load FILE.pdl)")
        from vrc.interpreter.errors import PdlError

        try:
            self.unit.runtime.activate(name)
        except PdlError as exc:
            raise PendantError(exc.message) from None
        if self.unit.state is UnitState.READY or self.unit.state is UnitState.ENDED:
            self.unit.state = UnitState.RUNNING
        return f"activated {name}\n"

    def _cmd_play(self, rest: str) -> str:
        if not rest:
            raise PendantError("usage: play FILE.pdl")
        reply = self._cmd_run(rest)
        self._run_until(lambda: self.unit.state is UnitState.ENDED, 600.0, "play")
        return reply + f"{self.unit.program_name} ended at t = {self.unit.time:.2f} s\n"

    def _cmd_hold(self, rest: str) -> str:
        self.unit.hold()
        return "held\n"

    def _cmd_start(self, rest: str) -> str:
        self.unit.resume()
        return "started\n"

    def _cmd_estop(self, rest: str) -> str:
        self._require_drives()
        self.unit.estop("pendant")
        self.advance(0.5)  # the quick stop ramps every axis down
        return f"E-STOP: {self.unit.fault}\n"

    def _cmd_reset(self, rest: str) -> str:
        self.unit.reset()
        return "reset\n"

    def _cmd_io(self, rest: str) -> str:
        if not rest:
            snap = self.unit.io.snapshot()
            if not snap:
                return "no port set\n"
            return "".join(f"{k} = {int(v) if isinstance(v, bool) else v}\n"
                           for k, v in snap.items())
        parts = rest.split()
        if len(parts) != 2:
            raise PendantError("usage: io $DIN[n] on|off   (or io $AIN[n] VALUE)")
        try:
            sig = parse_signal(parts[0])
        except ValueError as exc:
            raise PendantError(str(exc)) from None
        raw = parts[1].lower()
        if sig.kind.is_analog:
            try:
                value: bool | int = int(raw)
            except ValueError:
                raise PendantError(f"{sig} takes an integer, got {parts[1]!r}") from None
        elif raw in ("on", "true", "1"):
            value = True
        elif raw in ("off", "false", "0"):
            value = False
        else:
            raise PendantError(f"{sig} takes on or off, got {parts[1]!r}")
        self.unit.io.set_signal(sig, value, self.unit.time)
        return f"{sig} = {int(value) if isinstance(value, bool) else value}\n"

    def _cmd_wait(self, rest: str) -> str:
        words = shlex.split(rest)
        if len(words) == 1 and words[0] == "end":
            self._run_until(lambda: self.unit.state is UnitState.ENDED, 600.0, "wait end")
        elif len(words) == 2 and words[0] == "cycles":
            # an iteration has completed when the next one starts (cycle_marks are starts)
            def completed() -> int:
                return max(0, len(self.unit.cycle_marks) - 1)

            target = completed() + int(words[1])
            self._run_until(lambda: completed() >= target, 600.0, "wait cycles")
        elif len(words) == 1:
            try:
                seconds = float(words[0])
            except ValueError:
                raise PendantError("usage: wait SECONDS | wait end | wait cycles N") from None
            self.advance(seconds)
        else:
            raise PendantError("usage: wait SECONDS | wait end | wait cycles N")
        return self.status_line() + "\n"

    def _cmd_record(self, rest: str) -> str:
        words = rest.split()
        if words and words[0] == "start" and len(words) in (2, 3):
            if not re.fullmatch(r"[A-Za-z_]\w*", words[1]):
                raise PendantError("the recording name must be an identifier")
            interval = float(words[2]) if len(words) == 3 else 0.2
            self.recording = _Recording(words[1], interval, [self.unit.q.copy()],
                                        self.unit.time + interval)
            return f"recording {words[1]} every {interval:g} s\n"
        if words == ["stop"]:
            rec = self.recording
            if rec is None:
                raise PendantError("not recording")
            self.recording = None
            rec.samples.append(self.unit.q.copy())
            folder = self.program_path.parent if self.program_path else Path.cwd()
            path = folder / f"{rec.name}.pdl"
            path.write_text(lead_through_program(rec.name, rec.samples), encoding="latin-1")
            return f"recorded {len(rec.samples)} samples -> {path}\n"
        raise PendantError("usage: record start NAME [INTERVAL_S] | record stop")

    def _single_statement(self) -> str:
        rt = self.unit.runtime
        if rt is None:
            raise PendantError("no program loaded")
        if self.unit.state not in (UnitState.RUNNING, UnitState.HELD):
            self.unit.start_program()
        rt.set_single_step(self.unit.program_name, True)
        line_before = rt.current_line()
        self._run_until(lambda: rt.current_line() != line_before or
                        self.unit.state is UnitState.ENDED, 60.0, "step")
        return f"at line {rt.current_line()}\n"

    def _statement(self, text: str) -> str:
        rt = self.unit.runtime
        if rt is None:
            self.unit.ensure_runtime()
            rt = self.unit.runtime
        self._require_drives()
        handle = rt.execute_statement(text, self.unit.program_name)
        self._run_until(lambda: handle.done, 120.0, "statement")
        if handle.error is not None:
            from vrc.interpreter.errors import render

            return render(handle.error, text) + "\n"
        return "ok\n"


def _axis_rotation(axis: int, angle: float) -> np.ndarray:
    return {0: zyz_to_matrix(-90.0, math.degrees(angle), 90.0),  # Rx via Z-Y-Z
            1: zyz_to_matrix(0.0, math.degrees(angle), 0.0),
            2: zyz_to_matrix(math.degrees(angle), 0.0, 0.0)}[axis]


def lead_through_program(name: str, samples: list[np.ndarray], min_step_deg: float = 0.05) -> str:
    """A playable PDL2 program through recorded joint samples (rad): a JOINT move to the first,
    over-fly through the others, a stop at the last."""
    kept: list[np.ndarray] = []
    for q in samples:
        if not kept or np.degrees(np.abs(q - kept[-1])).max() >= min_step_deg:
            kept.append(q)
    if len(kept) > 1 and np.degrees(np.abs(samples[-1] - kept[-1])).max() > 0:
        kept.append(samples[-1])
    lines = [f"PROGRAM {name}", "-- recorded by lead-through on the vrc pendant", "BEGIN"]
    for k, q in enumerate(kept):
        values = ", ".join(f"{v:.4f}" for v in np.degrees(q))
        if k == 0 or k == len(kept) - 1:
            lines.append(f"  MOVE JOINT TO {{{values}}}")
        else:
            lines.append(f"  MOVEFLY JOINT TO {{{values}}} ADVANCE")
    lines.append(f"END {name}")
    return "\n".join(lines) + "\n"
