"""Programs of the shapes real COMAU cells use (tests/interpreter/shapes, our own text) check
clean, and the rules they exercise hold: EXPORTED FROM between programs present beside each
other, IMPORT of a present or an absent program, C4G text servers (DV4_CNTRL, keyword labels,
the 4-argument STR_XTRT), condition events combined in WHEN expressions, MOVE ABOUT, CANCEL ...
FOR ALL, open-array parameters.

The public programs these shapes stand for (COMAU's ROS 2 driver, CNR-STIIMA's C5G programs,
C4G student servers) are checked outside the repository (README, section of issue 11).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from vrc.interpreter.api import check_source, read_source
from vrc.interpreter.errors import Severity

SHAPES = Path(__file__).parent / "shapes"
FILES = sorted(SHAPES.glob("*.pdl"))


def _check(path: Path, known=frozenset()):
    prog, diags = check_source(read_source(path), str(path), known)
    assert prog is not None, diags
    errors = [d for d in diags if d.severity is Severity.ERROR]
    warnings = [d for d in diags if d.severity is Severity.WARNING]
    return errors, warnings


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_shape_checks_without_errors(path):
    errors, _ = _check(path)
    assert errors == []


def test_cell_programs_see_each_other_beside(tmp_path):
    # Checked from their folder, the servers find cell_lib.pdl: no "not present" warnings;
    # copied alone into an empty folder, every EXPORTED FROM cell_lib is reported.
    _, beside = _check(SHAPES / "arm_stream.pdl")
    assert not [w for w in beside if "not present" in w.message]
    shutil.copy(SHAPES / "arm_stream.pdl", tmp_path)
    errors, alone = _check(tmp_path / "arm_stream.pdl")
    assert errors == []
    missing = {w.message.split()[0] for w in alone if "cell_lib, which is not present" in w.message}
    assert {"g_phase", "g_stop", "g_fault", "g_log"} <= missing


def test_absent_import_turns_undeclared_names_into_warnings():
    path = SHAPES / "vendor_user.pdl"
    errors, warnings = _check(path)
    assert errors == []
    named = [w for w in warnings if "IMPORT 'vendor_lib' (line 4)" in w.message]
    assert {(w.span.line, w.span.col) for w in named} == {(9, 11), (10, 10), (12, 14), (15, 3)}
    # without the IMPORT clause the same names are errors
    text = read_source(path).replace("IMPORT 'vendor_lib'\n", "")
    _, diags = check_source(text, str(path))
    errors = sorted(d.message for d in diags if d.severity is Severity.ERROR)
    assert errors == ["undeclared name VL_MODE_LISTEN", "undeclared routine vl_mode_name",
                      "undeclared routine vl_set_mode", "undeclared variable vl_last_mode"]


def test_present_import_resolves_exported_names_only(tmp_path):
    errors, warnings = _check(SHAPES / "motion_app.pdl")
    assert errors == [] and warnings == []
    # a name motion_lib does not export stays undeclared (an error, not a warning)
    text = read_source(SHAPES / "motion_app.pdl").replace("ml_count + 1", "ml_private + 1")
    _, diags = check_source(text, str(SHAPES / "motion_app.pdl"))
    assert [d.message for d in diags if d.severity is Severity.ERROR] == [
        "undeclared name ml_private"]
    # imported types and routines are type-checked: ml_clamp returns REAL
    text = read_source(SHAPES / "motion_app.pdl").replace("r : REAL", "r : STRING[8]")
    _, diags = check_source(text, str(SHAPES / "motion_app.pdl"))
    assert [d.message for d in diags if d.severity is Severity.ERROR] == [
        "cannot assign REAL to STRING"]
    # the same program without its library beside it: the IMPORT is unresolved
    shutil.copy(SHAPES / "motion_app.pdl", tmp_path)
    errors, warnings = _check(tmp_path / "motion_app.pdl")
    assert errors == []
    assert {w.span.line for w in warnings if "IMPORT 'motion_lib'" in w.message} == {6, 10, 11, 12}
    # ... or found in a search folder (the UD: folder of a run)
    _, diags = check_source(read_source(tmp_path / "motion_app.pdl"),
                            str(tmp_path / "motion_app.pdl"), search_dirs=[SHAPES])
    assert diags == []


def test_c4g_server_constructs():
    errors, warnings = _check(SHAPES / "c4g_text_server.pdl")
    assert errors == []
    # DV4_CNTRL is a known predefined routine (a warning while not emulated, never undeclared)
    assert not [w for w in warnings if "undeclared" in w.message]
    text = read_source(SHAPES / "c4g_text_server.pdl")
    # GOTO a keyword label that does not exist is still an error
    _, diags = check_source(text.replace("GOTO read", "GOTO write"), "c4g_text_server.pdl")
    assert [d.message for d in diags if d.severity is Severity.ERROR] == [
        "GOTO to undefined label write"]
    # the 4-argument STR_XTRT writes its 4th argument: a constant there is an error
    _, diags = check_source(text.replace("vi_colon - 1, vs_verb)", "vi_colon - 1, ki_port)"),
                            "c4g_text_server.pdl")
    assert "cannot assign to constant ki_port" in [d.message for d in diags]
    # as a function it takes 3 arguments
    _, diags = check_source(text.replace("rest := STR_XTRT(rest, comma + 1, STR_LEN(rest) - comma)",
                                         "rest := STR_XTRT(rest, comma + 1, 2, piece)"),
                            "c4g_text_server.pdl")
    assert any("STR_XTRT with 4 arguments is a procedure" in d.message for d in diags)


def test_open_array_only_as_parameter():
    text = read_source(SHAPES / "events.pdl")
    _, diags = check_source(text.replace("start_jp : JOINTPOS NOSAVE",
                                         "start_jp : JOINTPOS NOSAVE\n  bad : ARRAY[*] OF REAL"),
                            "events.pdl")
    assert [d.message for d in diags if d.severity is Severity.ERROR] == [
        "ARRAY[*] (an open array) is only allowed for a routine parameter"]


def test_events_only_in_when_and_typed():
    base = read_source(SHAPES / "events.pdl")
    cases = {
        "paused := FALSE\n  waiting": ("paused := ERRORNUM 3\n  waiting",
                                        "the event ERRORNUM is only allowed in a WHEN condition"),
        "WHEN SEGMENT WAIT trail": ("WHEN SEGMENT WAIT start_jp",
                                    "SEGMENT WAIT needs a PATH, not JOINTPOS"),
        "SIGNAL SEGMENT trail": ("SIGNAL SEGMENT paused",
                                 "SIGNAL SEGMENT needs a PATH, not BOOLEAN"),
        "SIGNAL EVENT EV_PAUSE": ("SIGNAL EVENT p_via",
                                  "SIGNAL EVENT needs a number, not POSITION"),
        "MOVE ABOUT VEC(0, 0, 1)": ("MOVE ABOUT p_via",
                                    "MOVE ABOUT needs a VECTOR axis, not POSITION"),
    }
    for old, (new, message) in cases.items():
        assert old in base
        _, diags = check_source(base.replace(old, new), "events.pdl")
        assert [d.message for d in diags if d.severity is Severity.ERROR] == [message], old


def test_when_combines_error_events_with_or():
    text = read_source(SHAPES / "arm_stream.pdl")
    prog, _ = check_source(text, "arm_stream.pdl")
    from vrc.interpreter import ast as A

    cond = next(s for s in prog.body if isinstance(s, A.ConditionDef) and s.nodisable)
    first = cond.whens[0]
    assert first.kind is A.EventKind.BOOL
    assert isinstance(first.expr, A.Binary) and first.expr.op == "OR"
    kinds = [x.expr.kind for x in (first.expr.left, first.expr.right)]
    assert kinds == [A.EventType.ERRORCLASS, A.EventType.ERRORNUM]
    assert first.expr.left.expr.by == ("arm_exec",)
    # an unknown error class is an error
    _, diags = check_source(text.replace("EC_PROG", "EC_NOPE"), "arm_stream.pdl")
    assert "unknown error class EC_NOPE" in [d.message for d in diags]


def test_cancel_for_all_and_arms():
    from vrc.interpreter import ast as A
    from vrc.interpreter.parser import parse

    prog = parse(read_source(SHAPES / "events.pdl"), "events.pdl")
    cancels = [s for s in prog.body if isinstance(s, A.ArmStmt)]
    assert [(c.op, len(c.arms), c.all_arms) for c in cancels] == [
        (A.ArmOp.CANCEL_CURRENT, 1, False), (A.ArmOp.CANCEL_ALL, 0, True)]


def test_latin1_nel_byte_in_comment_keeps_line_numbers():
    # 0x85 (NEL) in a comment is not a line break: the diagnostic shows the right source line
    from vrc.interpreter.errors import render

    src = b"PROGRAM nel\nVAR x : INTEGER\nBEGIN\n  -- modalit\x85\r\n  x := y\r\nEND nel\n"
    text = src.decode("latin-1")
    _, diags = check_source(text, "nel.pdl")
    (err,) = [d for d in diags if d.severity is Severity.ERROR]
    assert (err.span.line, err.span.col) == (5, 8)
    assert render(err, text).splitlines()[1] == "    x := y"


def test_end_and_read_as_labels():
    # `end::` / `read::` with GOTO end / GOTO read (a real C4G server); the program's END
    # still ends it, and a routine body may hold such labels too
    src = """PROGRAM lbl NOHOLD
VAR n : INTEGER
ROUTINE r
VAR k : INTEGER
BEGIN
  k := 0
read::
  k := k + 1
  IF k < 3 THEN
    GOTO read
  ENDIF
END r
BEGIN
  n := 0
read::
  n := n + 1
  IF n > 2 THEN
    GOTO end
  ENDIF
  GOTO read
end::
  r
END lbl
"""
    prog, diags = check_source(src, "lbl.pdl")
    assert diags == []
    from vrc.interpreter import ast as A

    assert [s.name for s in prog.body if isinstance(s, A.Label)] == ["read", "end"]
    assert [s.name for s in prog.routines[0].body if isinstance(s, A.Label)] == ["read"]
    _, diags = check_source(src.replace("GOTO end", "GOTO ende"), "lbl.pdl")
    assert [d.message for d in diags] == ["GOTO to undefined label ende"]
