"""The `vrc` command line.

Each sub-command lives in its own module under :mod:`vrc.controller.commands` with ``HELP`` (one
line), ``configure(parser)`` and ``execute(args) -> int``. Exit codes (shared/DESIGN.md): 0 ok,
1 program error, 2 usage or input-file error, 3 fault. No user input produces a traceback.

Started as the ``vrc`` console script (``main()`` without an argv), ``run`` and ``check`` are
first offered to a warm server (:mod:`vrc.controller.server`); so this module imports nothing
heavy at its top — argparse and the commands come after that handover.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

EXIT_OK = 0
EXIT_PROGRAM_ERROR = 1
EXIT_USAGE = 2
EXIT_FAULT = 3

COMMANDS: tuple[str, ...] = ("run", "check", "pendant", "robots", "bench", "servo", "drives",
                             "replay", "server")
#: commands whose module lives outside vrc.controller.commands
_MODULES = {"server": "vrc.controller.server.command"}


def _load_commands(names: Sequence[str] = COMMANDS) -> dict[str, object]:
    import importlib

    modules = {}
    for name in names:
        module = _MODULES.get(name, f"vrc.controller.commands.{name}")
        try:
            modules[name] = importlib.import_module(module)
        except ModuleNotFoundError as exc:  # a sub-command not built yet is simply absent
            if exc.name != module:
                raise
    return modules


def _help_formatter():
    """argparse's help layout, with the terminal width found as ``shutil.get_terminal_size``
    finds it (``COLUMNS``, else the terminal of stdout, else 80) but without importing shutil
    (and through it bz2 and lzma): argparse builds a formatter for every argument it adds,
    so every `vrc` start paid for that import. (A class built on first use: argparse is
    imported after the handover to a warm server.)"""
    global _HelpFormatter
    if _HelpFormatter is None:
        import argparse

        class HelpFormatter(argparse.HelpFormatter):
            def __init__(self, prog, indent_increment=2, max_help_position=24, width=None):
                if width is None:
                    width = _terminal_columns() - 2
                super().__init__(prog, indent_increment, max_help_position, width)

        _HelpFormatter = HelpFormatter
    return _HelpFormatter


_HelpFormatter = None


def _terminal_columns(fallback: int = 80) -> int:
    try:
        columns = int(os.environ["COLUMNS"])
    except (KeyError, ValueError):
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns
        except (AttributeError, ValueError, OSError):
            columns = fallback
    return columns or fallback


def build_parser(modules: dict[str, object]):
    """The top-level parser (an ``argparse.ArgumentParser``) with one sub-parser per available
    command."""
    import argparse

    formatter = _help_formatter()
    parser = argparse.ArgumentParser(
        prog="vrc", description="Virtual robot controller (PDL2, motion planning, CiA 402 drives).",
        formatter_class=formatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in modules.items():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP,
                           formatter_class=formatter)
        module.configure(p)
        p.set_defaults(_execute=module.execute)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `vrc` console script; returns the process exit code. Without
    ``argv`` (the console script, ``python -m vrc``), `run` and `check` go to a warm server
    when one is listening (``VRC_SERVER``, :mod:`vrc.controller.server.client`); with an
    ``argv`` the command always runs in this process."""
    if argv is None:
        from vrc.controller.server import client

        code = client.handover(sys.argv)
        if code is not None:
            return code
        try:
            return _main(sys.argv[1:])
        finally:
            client.start_after()
    return _main(argv)


#: the options whose value is optional (``nargs="?"``) and a TCP port when given
_PORT_OPTIONS = ("--view",)


def _view_before_a_path(argv: list[str]) -> list[str]:
    """``vrc run --view PROGRAM.pdl``: the view on its default port, then the program.
    argparse would take the path for the port (``nargs="?"``), so such an option moves to the
    end, where it takes its default. A token with a dot or a slash is never a port; anything
    else (``--view abc``) is still parsed as a port and refused as one."""
    if "--" in argv:
        return argv
    kept, moved = [], []
    for i, token in enumerate(argv):
        following = argv[i + 1] if i + 1 < len(argv) else ""
        if (token in _PORT_OPTIONS and not following.startswith("-")
                and ("." in following or "/" in following)):
            moved.append(token)
        else:
            kept.append(token)
    return kept + moved


def _main(argv: Sequence[str]) -> int:
    """The command of ``argv``, in this process."""
    from vrc.controller.errors import ControllerError, ProgramError

    argv = list(argv)
    # `vrc check FILE` loads the check command only: the others' modules (and what they
    # import) are needed for `vrc --help` and their own runs, not at every start
    first = argv[0] if argv else None
    modules = _load_commands((first,) if first in COMMANDS else COMMANDS)
    parser = build_parser(modules)
    args = parser.parse_args(_view_before_a_path(argv))
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return int(args._execute(args))
    except ProgramError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_PROGRAM_ERROR
    except ControllerError as exc:
        print(f"vrc: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("vrc: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
