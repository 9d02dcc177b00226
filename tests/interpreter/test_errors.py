"""At least 30 distinct syntax, check and run-time errors: message, line and column."""

from __future__ import annotations

import pytest
from error_cases import CASES
from pdl_fakes import Clock, FakeArm, FakeIo
from vrc.interpreter.api import check_source
from vrc.interpreter.errors import PdlError, Severity, render
from vrc.interpreter.runtime import Runtime

EXPECTED = {
    'missing_then': ('unexpected end of line (expected THEN)', 9, 7, 1),
    'bad_char': ("unexpected character '?'", 9, 10, 1),
    'missing_endif': ("unexpected 'END'", 11, 1, 1),
    'unterminated_string': ('unexpected character "\'"', 9, 8, 1),
    'eof': ('unexpected end of file', 3, 9, 1),
    'assign_eq': ("unexpected '='", 9, 5, 1),
    'big_literal': ('integer literal 99999999999 does not fit in 32 bits', 9, 8, 1),
    'missing_do': ('unexpected end of line (expected DO)', 9, 10, 1),
    'undeclared': ('undeclared variable k', 9, 3, 1),
    'undeclared_expr': ('undeclared name zz', 9, 8, 1),
    'duplicate_var': ('duplicate declaration of i (first declared at line 2)', 3, 3, 1),
    'assign_type': ('cannot assign STRING to INTEGER', 9, 8, 1),
    'assign_real_to_int': ('cannot assign REAL to INTEGER', 9, 8, 1),
    'if_not_bool': ('IF condition must be BOOLEAN, not INTEGER', 9, 6, 1),
    'while_not_bool': ('WHILE condition must be BOOLEAN, not INTEGER', 9, 9, 1),
    'op_types': ('operator + needs numbers, not STRING and INTEGER', 9, 8, 1),
    'compare_types': ('cannot compare INTEGER with STRING', 9, 8, 1),
    'const_assign': ('cannot assign to constant k', 4, 3, 1),
    'readonly_sysvar': ('$PROG_ARM is read-only', 9, 3, 1),
    'input_port': ('$DIN is an input and cannot be assigned', 9, 3, 1),
    'goto_missing': ('GOTO to undefined label nowhere', 9, 3, 1),
    'move_nohold': ('MOVE in a NOHOLD program (only HOLD programs may move an arm)', 4, 3, 1),
    'move_dest_type': ('MOVE destination must be a POSITION or JOINTPOS, not INTEGER', 9, 11, 1),
    'arity_user': ('f takes 1 arguments, 2 given', 6, 3, 1),
    'arity_builtin': ('SIN takes 1 arguments, 2 given', 9, 8, 1),
    'param_type': ('cannot assign STRING to INTEGER', 6, 5, 1),
    'end_name': ('END u does not match PROGRAM t', 9, 5, 1),
    'unknown_sysvar': ('unknown system variable $NOT_A_VAR', 9, 8, 1),
    'undeclared_routine': ('undeclared routine nothing_here', 9, 3, 1),
    'edge_outside_when': ('a port edge (+/-) is only allowed in a WHEN condition', 9, 8, 1),
    'select_type': ('SELECT needs an INTEGER or STRING, not REAL', 9, 10, 2),
    'div_zero': ('division by zero', 10, 8, []),
    'real_div_zero': ('division by zero', 10, 8, []),
    'uninit': ('variable i is uninitialized', 9, 8, []),
    'index_range': ('index 3 out of range 1..2', 10, 3, []),
    'overflow': ('integer overflow', 10, 8, []),
    'string_len': ('string of length 4 does not fit in STRING[3]', 9, 3, []),
    'arm_ovr_range': ('$ARM_OVR := 150 is out of range 0..100', 9, 3, []),
    'unsupported_builtin': ('not supported in vrc: built-in routine WIN_CLEAR', 9, 3, []),
    'unreachable': ('unreachable position: outside the workspace', 10, 3, []),
    'call_stack': ('division by zero', 5, 8, ['f', 'g']),
}


@pytest.mark.parametrize(("cid", "phase", "src"), CASES, ids=[c[0] for c in CASES])
def test_error(cid, phase, src):
    expected = EXPECTED[cid]
    prog, diags = check_source(src, "t.pdl")
    errors = [d for d in diags if d.severity is Severity.ERROR]
    if phase != "run":
        message, line, col, _count = expected
        assert (errors[0].message, errors[0].span.line, errors[0].span.col) == (message, line, col)
        text = render(errors[0], src)
        assert text.startswith(f"t.pdl:{line}:{col}: error: {message}")
        assert text.splitlines()[2].index("^") == col + 1  # two-space indent, 1-based column
        return
    assert errors == []
    message, line, col, stack = expected
    clock = Clock()
    rt = Runtime(FakeArm(clock), FakeIo(clock))
    rt.load(prog)
    rt.activate("t")
    with pytest.raises(PdlError) as info:
        for k in range(1, 50):
            clock.now = k * 0.01
            rt.step(clock.now)
    exc = info.value
    assert (exc.message, exc.span.line, exc.span.col) == (message, line, col)
    assert [f.routine for f in exc.stack] == stack


def test_at_least_thirty_distinct_errors():
    assert len({v[0] for v in EXPECTED.values()}) >= 30
