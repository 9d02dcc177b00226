"""Convenience entry points: read, parse and check PDL2 files."""

from __future__ import annotations

from pathlib import Path

from vrc.interpreter import ast as A
from vrc.interpreter.checker import check
from vrc.interpreter.errors import Diagnostic, PdlError
from vrc.interpreter.parser import parse


def read_source(path: str | Path) -> str:
    """The text of a PDL2 file, decoded as Latin-1 (any byte is valid)."""
    return Path(path).read_bytes().decode("latin-1")


def check_source(text: str, file: str, known_programs=frozenset()) -> tuple[
        A.Program | None, list[Diagnostic]]:
    """Parse and check; returns the program (None on a syntax error) and all diagnostics."""
    try:
        program = parse(text, file)
    except PdlError as exc:
        return None, [exc.diagnostic()]
    return program, check(program, file, frozenset(known_programs))
