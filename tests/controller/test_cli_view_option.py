"""`--view` takes an optional port: `vrc run --view PROGRAM.pdl` is the view on its default port
and then the program (argparse alone took the program's path for the port and refused it)."""

from __future__ import annotations

from pathlib import Path

import pytest
from vrc.controller import cli
from vrc.controller.commands.run import DEFAULT_VIEW_PORT


def _parse(*argv: str):
    command = argv[0]
    parser = cli.build_parser(cli._load_commands((command,)))
    return parser.parse_args(cli._view_before_a_path(list(argv)))


def test_view_before_the_program_is_the_default_port():
    args = _parse("run", "--view", "prog.pdl", "--cycles", "2")
    assert args.view == DEFAULT_VIEW_PORT
    assert args.program == Path("prog.pdl")
    assert args.cycles == 2


def test_view_before_a_program_in_a_folder():
    args = _parse("run", "--view", "cell/prog.pdl")
    assert (args.view, args.program) == (DEFAULT_VIEW_PORT, Path("cell/prog.pdl"))


def test_a_port_given_is_the_port():
    args = _parse("run", "--view", "9000", "prog.pdl")
    assert (args.view, args.program) == (9000, Path("prog.pdl"))
    args = _parse("run", "prog.pdl", "--view")
    assert args.view == DEFAULT_VIEW_PORT


def test_a_word_is_still_refused_as_a_port(capsys):
    with pytest.raises(SystemExit) as done:
        _parse("run", "--view", "abc", "prog.pdl")
    assert done.value.code == 2
    assert "--view: not a port number: 'abc'" in capsys.readouterr().err


def test_the_replay_trace_after_view():
    args = _parse("replay", "--view", "trace.csv")
    assert args.view == DEFAULT_VIEW_PORT
