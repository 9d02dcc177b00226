"""`vrc run PROGRAM.pdl`: run a PDL2 program on the simulated controller and print a summary."""

from __future__ import annotations

import argparse
import gc
import sys
import time
from pathlib import Path

from vrc.controller.commands.choices import LAWS
from vrc.controller.errors import UsageError

HELP = "run a PDL2 program end to end (interpreter, planner, servo, CANopen drives, plant)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("program", type=Path, metavar="PROGRAM.pdl",
                        help="the program to activate")
    parser.add_argument("others", type=Path, nargs="*", metavar="OTHER.pdl",
                        help="more programs to load (ACTIVATE / SYS_CALL start them)")
    parser.add_argument("--ud", type=Path, metavar="DIR",
                        help="folder of the UD: device (default: the program's folder)")
    parser.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                        help="address NETT: server sockets listen on (default 127.0.0.1)")
    parser.add_argument("--port-offset", type=int, default=0, metavar="N",
                        help="add N to every TCP port the programs use")
    parser.add_argument("--robot", default="puma560", help="built-in robot or .toml file")
    parser.add_argument("--control", default="decentralized",
                        choices=LAWS, metavar="LAW", help="servo law: %(choices)s")
    parser.add_argument("--vars", type=Path, metavar="FILE",
                        help="variable file (default: PROGRAM.var beside the program)")
    parser.add_argument("--io", type=Path, metavar="FILE",
                        help="I/O scenario (default: PROGRAM.io.toml beside the program)")
    parser.add_argument("--cell", type=Path, metavar="FILE",
                        help="work cell: obstacles, contact surfaces, commanded force "
                             "(default: PROGRAM.cell.toml beside the program)")
    parser.add_argument("--cycles", type=_positive_int, metavar="N",
                        help="stop after N iterations of BEGIN CYCLE")
    parser.add_argument("--until", type=_positive_float, metavar="SECONDS",
                        help="stop at this simulated time")
    parser.add_argument("--override", type=float, default=100.0, metavar="PCT",
                        help="pendant speed override $ARM_OVR, 1..100 %% (default 100)")
    parser.add_argument("--realtime", action="store_true", help="pace the run at wall-clock speed")
    parser.add_argument("--trace", type=Path, metavar="FILE.csv", help="CSV row per bus cycle")
    parser.add_argument("--plot", type=Path, metavar="FILE.png", help="plot of the run")
    parser.add_argument("--can-log", type=Path, metavar="FILE",
                        help="bus traffic log: .log (candump), .asc or .blf")
    parser.add_argument("--bus", default="lockstep", metavar="lockstep|virtual|socketcan:CH",
                        help="CAN interface (default lockstep: deterministic, in-process)")
    parser.add_argument("--fidelity", choices=("full", "ideal"), default="full",
                        help="full: servo, CANopen drives and plant (default); ideal: a perfect "
                             "servo (the arm is where the plan says), for cycle-time studies")
    parser.add_argument("--statement-cost", type=_positive_float, default=20.0, metavar="US",
                        help="controller interpreter time per PDL2 statement in µs: a busy "
                             "loop runs tick/cost iterations per 10 ms tick (default 20)")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.add_argument("--view", nargs="?", const=DEFAULT_VIEW_PORT, type=port_number,
                        metavar="PORT",
                        help=f"serve a live 3-D view on http://127.0.0.1:PORT/ (default "
                             f"{DEFAULT_VIEW_PORT}; 0 = any free port); give it after PROGRAM")
    add_view_fps(parser)
    parser.add_argument("--inject", action="append", default=[], type=_injection,
                        metavar="KIND:NODE@S",
                        help="provoke a fault: drive|heartbeat|tpdo|node on a drive at a time "
                             "(repeatable), e.g. drive:3@1.5")


DEFAULT_VIEW_PORT = 8080


def port_number(text: str) -> int:
    """A TCP port 0..65535 (0 = any free port)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be within 0..65535, got {value}")
    return value


def add_view_fps(parser: argparse.ArgumentParser) -> None:
    """``--view-fps``: the rate of the view's snapshots and of the browser's drawing."""
    parser.add_argument("--view-fps", type=_positive_float, default=None, metavar="FPS",
                        help="frames per second of the --view page (default 10; the browser "
                             "draws no faster: a software renderer costs a core at 30)")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _injection(text: str):
    from vrc.controller.unit import Injection

    try:
        return Injection.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _check_bind(address: str) -> None:
    import ipaddress

    try:
        ipaddress.IPv4Address(address)
    except ValueError:
        raise UsageError(f"--bind: not an IPv4 address: {address!r}") from None


def _companion(program: Path, explicit: Path | None, suffix: str) -> Path | None:
    if explicit is not None:
        if not explicit.is_file():
            raise UsageError(f"{explicit}: file not found")
        return explicit
    candidate = program.with_suffix(suffix)
    return candidate if candidate.is_file() else None


class _Progress:
    """A one-line progress indicator on stderr, for runs longer than a few seconds of wall time
    when stderr is a terminal."""

    def __init__(self, total: float | None):
        self.enabled = sys.stderr.isatty()
        self.total = total
        self.start = time.perf_counter()
        self.last = 0.0
        self.shown = False

    def __call__(self, sim_t: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.start < 2.0 or now - self.last < 0.25:
            return
        self.last = now
        self.shown = True
        if self.total:
            frac = min(sim_t / self.total, 1.0)
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r[{bar:<30}] {sim_t:7.2f}/{self.total:g} s simulated")
        else:
            sys.stderr.write(f"\r{sim_t:8.2f} s simulated, {now - self.start:6.1f} s wall")
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


def execute(args: argparse.Namespace) -> int:
    # Start-up builds about a million objects that live for the whole run (modules, the robot
    # model, the parser, numba's typing tables): no garbage collection scans them while they
    # are built (0.1 s of CPU), and frozen once built, no later one does either.
    gc.disable()
    try:
        unit, view, program, trace, scratch = _build(args)
        gc.freeze()
    finally:
        gc.enable()
    return _run(args, unit, view, program, trace, scratch)


def _build(args: argparse.Namespace):
    """The control unit of ``args``, its program loaded (and the live view, the trace path)."""
    from vrc.controller.unit import ControlUnit, RunOptions

    if args.bus != "lockstep":
        from vrc.controller.live import parse_bus

        try:
            parse_bus(args.bus)
        except ValueError as exc:
            raise UsageError(f"--bus: {exc}") from None
    program: Path = args.program
    if program.suffix.lower() != ".pdl" or not program.is_file():
        raise UsageError(f"{program}: no such PDL2 program (.pdl)")
    for other in args.others:
        if other.suffix.lower() != ".pdl" or not other.is_file():
            raise UsageError(f"{other}: no such PDL2 program (.pdl)")
    if args.ud is not None and not args.ud.is_dir():
        raise UsageError(f"--ud: {args.ud} is not a folder")
    if not 0 <= args.port_offset < 65536:
        raise UsageError(f"--port-offset: must be within 0..65535, got {args.port_offset}")
    _check_bind(args.bind)
    if args.can_log is not None and args.can_log.suffix.lower() not in (".log", ".asc", ".blf"):
        raise UsageError(f"--can-log: use a .log, .asc or .blf file, got {args.can_log}")
    trace = args.trace
    scratch = None
    if args.plot is not None and trace is None:
        import tempfile

        scratch = Path(tempfile.mkstemp(prefix="vrc-trace-", suffix=".csv")[1])
        trace = scratch
    options = RunOptions(
        program=program, robot=args.robot, control=args.control,
        vars_file=_companion(program, args.vars, ".var"),
        io_file=_companion(program, args.io, ".io.toml"),
        cycles=args.cycles, until=args.until, override=args.override, realtime=args.realtime,
        trace=trace, can_log=args.can_log, inject=tuple(args.inject), bus=args.bus,
        ud=args.ud, bind=args.bind, port_offset=args.port_offset, programs=tuple(args.others),
        fidelity=args.fidelity, statement_cost_us=args.statement_cost,
        cell=_companion(program, args.cell, ".cell.toml"),
    )
    out = sys.stderr if args.json else sys.stdout

    def write(text: str) -> None:
        out.write(text)
        out.flush()

    unit = ControlUnit(options, write=write)
    unit.load(program, options.vars_file)
    view = (_open_view(unit, program, args.view, args.view_fps) if args.view is not None
            else None)
    if view is not None:
        unit.skip_quiet_cycles = False  # the view shows every cycle (ideal fidelity skips some)
    return unit, view, program, trace, scratch


def _run(args: argparse.Namespace, unit, view, program: Path, trace: Path | None,
         scratch: Path | None) -> int:
    """Run the built unit; plot, print the summary; the exit code."""
    progress = _Progress(args.until)
    try:
        # the control loop publishes its state for the view (and sizes its blocks of cycles)
        summary = unit.run(progress if view is None else view.publisher(progress, unit))
    finally:
        progress.close()
        if view is not None:
            _linger(view)
            view.close()
    try:
        if args.plot is not None:
            from vrc.controller.plots import plot_trace
            from vrc.controller.trace import read_trace

            try:
                plot_trace(read_trace(trace), args.plot, unit.robot.tau_peak, program.name)
            except OSError as exc:
                raise UsageError(f"--plot: cannot write {args.plot}: {exc.strerror}") from None
    finally:
        if scratch is not None:
            scratch.unlink(missing_ok=True)
    if args.json:
        print(summary.to_json())
    else:
        print(summary.to_text())
    if summary.exit_code != 0 and summary.message:
        print(summary.message, file=sys.stderr)
    return summary.exit_code


def _open_view(unit, program: Path, port: int, fps: float | None = None):
    """The live 3-D view of the run (its URL on stderr), with the work cell when one exists;
    ``fps`` frames per second (None: the view's default)."""
    from vrc.controller.view.live import LiveView, snapshot_of

    view = LiveView(unit.robot, port, title=f"vrc run {program.name}", rate_hz=fps)
    if getattr(unit, "cell", None) is not None:  # --cell FILE or PROGRAM.cell.toml
        view.show_cell(unit.cell)
    else:
        show_cell_beside(view, program)
    view.attach(lambda: snapshot_of(unit))
    print(f"view: {view.url}", file=sys.stderr, flush=True)
    return view


def show_cell_beside(view, program: Path | None) -> None:
    """Draw PROGRAM.cell.toml beside the program, when the work-cell module and file exist."""
    if program is None:
        return
    try:
        from vrc.controller.cell import load_cell
    except ImportError:  # the work-cell module is not part of this build
        return
    path = program.with_name(program.stem + ".cell.toml")
    if path.is_file():
        view.show_cell(load_cell(path))


def _linger(view) -> None:
    """On a terminal, keep the page up after the run until Ctrl-C (the last state stays)."""
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        return
    print(f"view: the run has ended; {view.url} stays up until Ctrl-C", file=sys.stderr)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
