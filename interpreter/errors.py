"""Errors and diagnostics of the PDL2 layer, and their one renderer.

Every error raised by :mod:`interpreter` derives from :class:`PdlError` and carries a
:class:`Span` (file, 1-based line and column, end line and column). Run-time errors also carry
the routine call stack. :func:`render` produces the text shown by ``vrc check`` / ``vrc run`` /
the pendant::

    file:line:col: error: message
      <source line>
      ^^^^^
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum


@dataclass(frozen=True, slots=True)
class Span:
    """A source range: 1-based ``line``/``col``; ``end_line``/``end_col`` exclusive end column."""

    file: str
    line: int
    col: int
    end_line: int
    end_col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


NO_SPAN = Span("<none>", 0, 0, 0, 0)


class Severity(StrEnum):
    """Severity of a diagnostic."""

    ERROR = "error"
    WARNING = "warning"


@dataclass(frozen=True, slots=True)
class Frame:
    """One entry of a run-time call stack: a routine (or program body) and the calling span."""

    routine: str
    span: Span


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """A message tied to a span: check-time errors and warnings, and rendered run-time errors."""

    severity: Severity
    message: str
    span: Span
    stack: tuple[Frame, ...] = field(default=())


class PdlError(Exception):
    """Root of every error of the PDL2 layer; ``span`` says where, ``message`` what."""

    kind = "error"

    def __init__(self, message: str, span: Span = NO_SPAN, stack: tuple[Frame, ...] = ()):
        super().__init__(message)
        self.message = message
        self.span = span
        self.stack = stack

    def __str__(self) -> str:
        return f"{self.span}: error: {self.message}"

    def diagnostic(self) -> Diagnostic:
        """This error as a :class:`Diagnostic`."""
        return Diagnostic(Severity.ERROR, self.message, self.span, self.stack)


class PdlSyntaxError(PdlError):
    """The source text does not follow the PDL2 grammar."""


class PdlCheckError(PdlError):
    """Semantic errors found by the checker; ``diagnostics`` holds all of them."""

    def __init__(self, diagnostics: list[Diagnostic]):
        errors = [d for d in diagnostics if d.severity is Severity.ERROR]
        first = errors[0] if errors else diagnostics[0]
        super().__init__(first.message, first.span)
        self.diagnostics = diagnostics


class PdlRuntimeError(PdlError):
    """An error while running a program (division by zero, index out of range, ...)."""


class PdlUnsupportedError(PdlRuntimeError):
    """Execution reached a predefined PDL2 feature that vrc does not emulate."""


class VarFileError(PdlError):
    """A variable file (``name.var``) is malformed or does not match the program."""


def render(diag: Diagnostic | PdlError, source: str | None = None) -> str:
    """Render a diagnostic as ``file:line:col: severity: message`` plus source line and caret.

    ``source`` is the full text of the file the span refers to (latin-1 decoded); without it
    only the first line is produced. Run-time call stacks follow as ``  in routine at file:line``.
    """
    if isinstance(diag, PdlError):
        diag = diag.diagnostic()
    span = diag.span
    out = [f"{span.file}:{span.line}:{span.col}: {diag.severity}: {diag.message}"]
    if source is not None and span.line > 0:
        # Lines end at "\n" only, as the lexer counts them (str.splitlines would also split at
        # form feeds and at the Latin-1 byte 0x85, seen in real programs' comments).
        lines = source.split("\n")
        if span.line <= len(lines):
            text = lines[span.line - 1].rstrip("\r").expandtabs(1)
            start = max(span.col - 1, 0)
            if span.end_line == span.line and span.end_col > span.col:
                width = span.end_col - span.col
            else:
                width = max(len(text.rstrip()) - start, 1)
            out.append("  " + text)
            out.append("  " + " " * start + "^" * max(width, 1))
    for frame in reversed(diag.stack):
        out.append(f"  in {frame.routine} at {frame.span}")
    return "\n".join(out)
