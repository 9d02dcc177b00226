"""Real COMAU PDL2 programs (tests/interpreter/real, see README there) parse and check clean."""

from __future__ import annotations

from pathlib import Path

import pytest
from vrc.interpreter.api import check_source, read_source
from vrc.interpreter.errors import Severity

REAL = Path(__file__).parent / "real"
FILES = sorted(REAL.glob("*.pdl"))
KNOWN = frozenset({"pdl_tcp_functions", "state_server", "arm1_handler"})


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_real_program_checks_without_errors(path):
    prog, diags = check_source(read_source(path), str(path), KNOWN)
    assert prog is not None
    assert [d for d in diags if d.severity is Severity.ERROR] == []
    # predefined names vrc does not emulate are reported as warnings, not silently accepted
    assert any("not emulated" in d.message for d in diags)


def test_three_real_programs_present():
    assert len(FILES) >= 3
