"""Convenience entry points: read, parse and check PDL2 files."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from vrc.interpreter import ast as A
from vrc.interpreter.checker import check
from vrc.interpreter.errors import Diagnostic, PdlError, Severity
from vrc.interpreter.parser import parse


def read_source(path: str | Path) -> str:
    """The text of a PDL2 file, decoded as Latin-1 (any byte is valid)."""
    return Path(path).read_bytes().decode("latin-1")


def find_program(name: str, dirs: Iterable[str | Path]) -> Path | None:
    """``name.pdl`` in the first of ``dirs`` that holds it (file names compared in any case)."""
    want = f"{name}.pdl".lower()
    for d in dirs:
        d = Path(d)
        if not d.is_dir():
            continue
        exact = d / f"{name}.pdl"
        if exact.is_file():
            return exact
        for p in d.iterdir():
            if p.name.lower() == want and p.is_file():
                return p
    return None


def resolve_imports(program: A.Program, file: str,
                    search_dirs: Iterable[str | Path] = ()) -> dict[str, A.Program]:
    """The programs of ``program``'s ``IMPORT 'x'`` clauses found as ``x.pdl`` beside ``file``
    or in ``search_dirs`` (the ``UD:`` folder), parsed; absent or unparsable ones are left out
    (the checker then treats that IMPORT as unresolved)."""
    dirs = [Path(file).parent, *search_dirs]
    out: dict[str, A.Program] = {}
    for imp in program.import_decls:
        path = find_program(imp.name, dirs)
        if path is None or imp.name.upper() in out:
            continue
        try:
            out[imp.name.upper()] = parse(read_source(path), str(path))
        except (OSError, PdlError):
            continue
    return out


def present_programs(program: A.Program, file: str,
                     search_dirs: Iterable[str | Path] = ()) -> frozenset[str]:
    """Names of the programs ``program`` refers to (EXPORTED FROM, ACTIVATE, ...) whose
    ``.pdl`` file is beside ``file`` or in ``search_dirs``."""
    dirs = [Path(file).parent, *search_dirs]
    names = {v.exported_from for v in program.vars if v.exported_from}
    names |= {r.exported_from for r in program.routines if r.exported_from}
    names |= _program_names(program)
    names.discard(program.name)
    return frozenset(n for n in names if find_program(n, dirs) is not None)


def _program_names(program: A.Program) -> set[str]:
    """Program names in ACTIVATE / DEACTIVATE / PAUSE / UNPAUSE and WHEN ... BY prog."""
    out: set[str] = set()
    todo: list = [program.body, *(r.body for r in program.routines if r.body)]
    while todo:  # iterative: bodies nest as deep as the parser allows
        x = todo.pop()
        if isinstance(x, tuple):
            todo.extend(x)
        elif isinstance(x, A.ProgStmt):
            out.update(x.progs)
        elif isinstance(x, A.Event):
            out.update(b for b in x.by if b.upper() != "ANY")
        elif hasattr(x, "__dataclass_fields__"):
            todo.extend(getattr(x, f) for f in x.__dataclass_fields__ if f != "span")
    return out


def check_source(text: str, file: str, known_programs=frozenset(),
                 search_dirs: Iterable[str | Path] = ()) -> tuple[A.Program | None,
                                                                   list[Diagnostic]]:
    """Parse and check; returns the program (None on a syntax error) and all diagnostics.

    Programs named in ``known_programs`` count as present; so do those the program refers to
    whose ``name.pdl`` is beside ``file`` or in ``search_dirs``, and ``IMPORT 'name'`` resolves
    the exported names of such a file.
    """
    try:
        program = parse(text, file)
    except PdlError as exc:
        return None, [exc.diagnostic()]
    dirs = tuple(search_dirs)
    imported = resolve_imports(program, file, dirs)
    known = frozenset(known_programs) | present_programs(program, file, dirs)
    try:
        return program, check(program, file, known, imported)
    except RecursionError:  # the parser's nesting limits should make this unreachable
        return program, [Diagnostic(Severity.ERROR, "the program nests too deeply for vrc's "
                                    "checker", program.span)]
