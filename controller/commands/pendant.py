"""`vrc pendant`: the virtual teach pendant (interactive, or scripted from standard input)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vrc.controller.commands.choices import LAWS

HELP = "virtual teach pendant: jog, teach, run, hold, I/O, typed PDL2 statements, lead-through"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="puma560")
    parser.add_argument("--program", type=Path, metavar="FILE.pdl")
    parser.add_argument("--control", default="decentralized", choices=LAWS, metavar="LAW",
                        help="servo law: %(choices)s")
    parser.add_argument("--io", type=Path, metavar="FILE", help="I/O scenario")
    parser.add_argument("--no-drives", action="store_true", help="start with the drives off")


def execute(args: argparse.Namespace) -> int:
    from vrc.controller.pendant.session import PendantSession

    io_file = args.io
    if io_file is None and args.program is not None:
        candidate = args.program.with_suffix(".io.toml")
        io_file = candidate if candidate.is_file() else None
    session = PendantSession(args.robot, args.control, args.program, io_file)
    if not args.no_drives:
        session.unit.drives_on()
    try:
        if sys.stdin.isatty() and sys.stdout.isatty():
            from vrc.controller.pendant.tui import run_interactive

            return run_interactive(session)
        return _scripted(session)
    finally:
        session.close()


def _scripted(session) -> int:
    # scripted: one command per line, time advances only inside the commands
    status = 0
    for raw in sys.stdin:
        line = raw.rstrip("\n")
        if not line.strip():
            continue
        print(f"vrc> {line}")
        reply = session.execute(line)
        if reply:
            print(reply, end="" if reply.endswith("\n") else "\n", flush=True)
        if reply.startswith("error:"):
            status = 1
        if line.strip().lower() in ("quit", "exit"):
            break
    return status
