"""`vrc drives`: serve the emulated CiA 402 drives of a robot (and the arm's physics) on a live
CAN bus for someone else's master, paced by the wall clock; Ctrl-C or SIGTERM ends it with the
trace and the logs flushed."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from vrc.controller.errors import UsageError

HELP = "serve the robot's emulated CiA 402 drives (with the arm's physics) to any CANopen master"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="puma560", help="built-in robot or .toml file")
    parser.add_argument("--bus", default="virtual:vrc", metavar="socketcan:CH|virtual:NAME",
                        help="CAN interface and channel (default virtual:vrc)")
    parser.add_argument("--nodes", metavar="A-B|A,B,...",
                        help="node IDs of the joints, one per joint (default 1..dof)")
    parser.add_argument("--eds-out", type=Path, metavar="DIR",
                        help="write one EDS per node (its own values) into DIR")
    parser.add_argument("--trace", type=Path, metavar="FILE.csv", help="CSV row per SYNC")
    parser.add_argument("--plot", type=Path, metavar="FILE.png", help="plot of the session")
    parser.add_argument("--can-log", type=Path, metavar="FILE",
                        help="bus traffic log: .log (candump), .asc or .blf")
    parser.add_argument("--until", type=_positive_float, metavar="SECONDS",
                        help="stop after this many seconds of the drives' clock")
    parser.add_argument("--inject", action="append", default=[], type=_injection,
                        metavar="KIND:NODE@S[:EMCY]",
                        help="provoke a fault: drive|heartbeat|tpdo|node on a node at a time "
                             "(repeatable), e.g. drive:3@1.5:0x2310")
    parser.add_argument("--payload", type=_non_negative_float, default=0.0, metavar="KG",
                        help="a payload at the tool the master does not know about")
    parser.add_argument("--inner-rate", type=_positive_float, default=4000.0, metavar="HZ",
                        help="drive loops and plant integration rate (default 4000)")
    parser.add_argument("--sync-loss", type=_positive_float, default=1.5, metavar="PERIODS",
                        help="a SYNC is overdue after this many cycle periods 0x1006 "
                             "(default 1.5, as CANopenNode; raise it for a master on a busy host)")
    parser.add_argument("--clock", choices=("wall", "sync"), default="wall",
                        help="wall: real time (default); sync: one cycle period per SYNC, for "
                             "hosts too slow for real time (the wall clock while no SYNC comes)")
    parser.add_argument("--no-status", action="store_true",
                        help="no status line (it is shown only on a terminal anyway)")


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def _positive_float(text: str) -> float:
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _non_negative_float(text: str) -> float:
    value = _number(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be ≥ 0, got {text}")
    return value


def _injection(text: str):
    from vrc.controller.drive_server import parse_injection

    try:
        return parse_injection(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def execute(args: argparse.Namespace) -> int:
    from vrc.controller.drive_server import ClockMode, DriveServer, ServeOptions, plot_session

    if args.can_log is not None and args.can_log.suffix.lower() not in (".log", ".asc", ".blf"):
        raise UsageError(f"--can-log: use a .log, .asc or .blf file, got {args.can_log}")
    trace = args.trace
    scratch = None
    if args.plot is not None and trace is None:
        import tempfile

        scratch = Path(tempfile.mkstemp(prefix="vrc-drives-", suffix=".csv")[1])
        trace = scratch
    options = ServeOptions(
        robot=args.robot, bus=args.bus, nodes=args.nodes, eds_out=args.eds_out, trace=trace,
        can_log=args.can_log, until=args.until, inject=tuple(args.inject),
        payload_kg=args.payload, inner_rate_hz=args.inner_rate, sync_loss_periods=args.sync_loss,
        clock=ClockMode(args.clock),
        status=sys.stderr.isatty() and not args.no_status,
    )

    def status(text: str) -> None:
        # event lines go to stdout, the status line (carriage returns) to the terminal
        stream = sys.stderr if text.startswith("\r") else sys.stdout
        stream.write(text)
        stream.flush()

    try:
        server = DriveServer(options, write=status)
        # from here on SIGTERM ends the session like Ctrl-C: trace and logs flushed
        previous = signal.signal(signal.SIGTERM, lambda *_: server.stop())
        try:
            if args.eds_out is not None:
                for path in server.write_eds_files(args.eds_out):
                    print(f"wrote {path}", flush=True)
            ids = ", ".join(map(str, server.node_ids))
            payload = f", payload {args.payload:g} kg" if args.payload else ""
            print(f"vrc drives: {server.robot.name}, nodes {ids} on "
                  f"{server.kind}:{server.channel}{payload}; Ctrl-C ends", flush=True)
            summary = server.serve()
        finally:
            signal.signal(signal.SIGTERM, previous)
        print(summary.to_text(), flush=True)
        if args.plot is not None:
            if summary.trace_rows:
                plot_session(trace, args.plot, server.robot)
                print(f"wrote {args.plot}", flush=True)
            else:
                print(f"--plot: no SYNC received, {args.plot} not written", file=sys.stderr)
    finally:
        if scratch is not None:
            scratch.unlink(missing_ok=True)
    return 0
