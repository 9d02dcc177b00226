"""Mutated golden programs only ever raise PdlError, and parse in bounded time."""

from __future__ import annotations

import contextlib
import re
import time
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
from vrc.interpreter.api import check_source
from vrc.interpreter.errors import PdlError

GOLDEN = Path(__file__).parent / "golden"
SOURCES = [p.read_text(encoding="latin-1") for p in sorted(GOLDEN.glob("*.pdl"))]
_TOKEN = re.compile(r"\s+|[A-Za-z_$][A-Za-z0-9_]*|\d+\.?\d*|'[^']*'|\"[^\"]*\"|::|:=|<>|<=|>=|.")


def _tokens(text: str) -> list[str]:
    return _TOKEN.findall(text)


@st.composite
def mutated(draw):
    src = draw(st.sampled_from(SOURCES))
    toks = _tokens(src)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["drop", "dup", "swap", "bytes"]))
        i = draw(st.integers(0, len(toks) - 1))
        if op == "drop":
            del toks[i]
        elif op == "dup":
            toks.insert(i, toks[i])
        elif op == "swap":
            j = draw(st.integers(0, len(toks) - 1))
            toks[i], toks[j] = toks[j], toks[i]
        else:
            junk = draw(st.binary(min_size=1, max_size=6)).decode("latin-1")
            toks.insert(i, junk)
    return "".join(toks)


@settings(max_examples=60, deadline=None)
@given(mutated())
def test_mutations_raise_only_pdl_errors(src):
    t0 = time.perf_counter()
    with contextlib.suppress(PdlError):  # any other exception fails the test
        check_source(src, "m.pdl")
    assert time.perf_counter() - t0 < 2.0  # bounded parse + check time


STATEMENT_WORDS = ["MOVE", "LINEAR", "TO", "home", "$DOUT[3]", ":=", "ON", "WRITE", "LUN_CRT",
                   "(", ")", "'x'", ",", "NL", "n", "+", "1", "IF", "THEN", "ENDIF", ";", "WITH",
                   "$LIN_SPD", "=", "0.2", "DELAY", "CONDITION[1]", "ENABLE", "\n", "--", "$"]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from(STATEMENT_WORDS), max_size=8).map(" ".join)
       | st.binary(max_size=12).map(lambda b: b.decode("latin-1")))
def test_typed_statements_never_raise(text):
    from pdl_fakes import Clock, FakeArm, FakeIo
    from vrc.interpreter.parser import parse
    from vrc.interpreter.runtime import Runtime

    clock = Clock()
    rt = Runtime(FakeArm(clock), FakeIo(clock))
    rt.load(parse("PROGRAM p\nVAR home : POSITION\n  n : INTEGER\nBEGIN\nEND p\n", "p.pdl"))
    handle = rt.execute_statement(text, "p")  # bad input: an error on the handle, no exception
    for k in range(1, 5):
        rt.step(k * 0.5)
    assert handle.done or not handle.error
    if handle.error is not None:
        assert isinstance(handle.error, PdlError)
        assert handle.render().startswith("<pendant>:")
