"""The parser's own LALR loop and lexer against lark's: same tokens, same AST, same spans.

interpreter.parser drives lark's parse table and contextual-lexer regexes with a lean loop of
its own (speed). lark's lexer is the oracle here: on every golden, real and error-case program
both lexers must give identical tokens (type, text, start and end line/column) and the parses
identical ASTs (spans included).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from error_cases import CASES
from vrc.interpreter.errors import PdlError
from vrc.interpreter.parser import _lark

HERE = Path(__file__).parent
FILES = sorted([*HERE.glob("golden/*.pdl"), *HERE.glob("real/*.pdl")])
TEXTS = [(p.name, p.read_bytes().decode("latin-1")) for p in FILES]
TEXTS += [(cid, src) for cid, _phase, src in CASES]


def _run(text: str, lexer_name: str):
    engine = _lark()
    tokens_fn = getattr(engine, lexer_name)
    seen = []

    def recording(text, position):
        for tok in tokens_fn(text, position):
            seen.append((tok.type, str(tok), tok.line, tok.column, tok.end_line, tok.end_column))
            yield tok

    engine.builder.file = "x.pdl"
    try:
        result = engine._parse(text, "start", recording)
    except PdlError as exc:
        result = ("error", exc.message, exc.span)
    except Exception as exc:  # lark's syntax errors: compare their kind and place
        result = ("lark", type(exc).__name__, getattr(exc, "line", None),
                  getattr(exc, "column", None))
    return seen, result


@pytest.mark.parametrize(("name", "text"), TEXTS, ids=[t[0] for t in TEXTS])
def test_fast_lexer_and_loop_agree_with_lark(name, text):
    fast_tokens, fast = _run(text, "_tokens")
    lark_tokens, slow = _run(text, "_lark_tokens")
    if isinstance(fast, tuple) and fast[:2] == ("lark", "_LexFallback"):
        # no terminal of the parser state matches: the fast lexer gives way to lark's, which
        # reports the error; up to there the tokens are the same
        assert fast_tokens == lark_tokens[: len(fast_tokens)]
        assert slow[0] in ("lark", "error")
        return
    assert fast_tokens == lark_tokens
    assert fast == slow


def test_statement_entry_point_parses_one_statement():
    from vrc.interpreter import ast as A
    from vrc.interpreter.parser import parse_statement

    s = parse_statement("MOVE LINEAR TO home")
    assert isinstance(s, A.Move) and s.interp == "LINEAR"
    assert (s.span.file, s.span.line, s.span.col, s.span.end_col) == ("<pendant>", 1, 1, 20)
