"""POS_TO_JNTP, JNTP_TO_POS and POS_XTRT through the optional kinematics of the arm port,
checked against the closed-form planar 2R formulas (link lengths 400 and 300 mm)."""

from __future__ import annotations

import math

import pytest
from pdl_fakes import Clock, FakeArm, FakeIo, Planar2RArm
from vrc.interpreter.api import check_source
from vrc.interpreter.errors import PdlRuntimeError, PdlUnsupportedError
from vrc.interpreter.parser import parse
from vrc.interpreter.runtime import Runtime

KIN = """PROGRAM kin
VAR j, back, elbow : JOINTPOS
  p, q : POSITION
  x, y, z, a, e, r : REAL
  c : STRING[8]
BEGIN
  j := {30, 60}
  JNTP_TO_POS(j, p)
  WRITE LUN_CRT (p.X::8::3, ' ', p.Y::8::3, ' ', p.A::6::2, NL)
  POS_TO_JNTP(p, back)
  POS_XTRT(p, x, y, z, a, e, r, c)
  WRITE LUN_CRT (x::8::3, y::8::3, z::6::1, a::6::1, e::6::1, r::6::1, ' [', c, ']', NL)
  $TOOL := POS(100, 0, 0, 0, 0, 0, '')
  JNTP_TO_POS(j, q)
  p.CNFG := 'E'
  $TOOL := POS(0, 0, 0, 0, 0, 0, '')
  POS_TO_JNTP(p, elbow)
END kin
"""


def _run(arm_cls, src=KIN):
    clock = Clock()
    rt = Runtime(arm_cls(clock), FakeIo(clock))
    rt.load(parse(src, "kin.pdl"))
    rt.activate("kin")
    rt.step(0.01)
    return rt


def _fk(q1, q2, l1=400.0, l2=300.0):
    t1, t12 = math.radians(q1), math.radians(q1 + q2)
    return l1 * math.cos(t1) + l2 * math.cos(t12), l1 * math.sin(t1) + l2 * math.sin(t12)


def test_forward_and_inverse_kinematics_match_the_2r_formulas():
    _, diags = check_source(KIN, "kin.pdl")
    assert diags == []
    rt = _run(Planar2RArm)
    assert rt.errors == [] and rt.idle
    x, y = _fk(30.0, 60.0)
    assert rt.console[0] == f"{x:8.3f} {y:8.3f} {90.0:6.2f}\n"
    cells = rt.compiled["KIN"].cells
    assert cells["BACK"].v.values == pytest.approx((30.0, 60.0), abs=1e-9)  # round trip
    assert rt.console[1] == f"{x:8.3f}{y:8.3f}{0:6.1f}{90:6.1f}{0:6.1f}{0:6.1f} []\n"
    q = cells["Q"].v  # a 100 mm tool along the flange x axis, rotated by q1 + q2 = 90 deg
    assert (q.x, q.y) == pytest.approx((x, y + 100.0), abs=1e-9)
    # cnfg 'E' picks the other elbow branch: q2 = -60 deg, and it reaches the same point
    e1, e2 = cells["ELBOW"].v.values
    assert e2 == pytest.approx(-60.0, abs=1e-9)
    assert _fk(e1, e2) == pytest.approx((x, y), abs=1e-9)


def test_unreachable_position_is_a_run_time_error_at_the_call():
    src = ("PROGRAM kin\nVAR j : JOINTPOS\nBEGIN\n"
           "  POS_TO_JNTP(POS(2000, 0, 0, 0, 0, 0, ''), j)\nEND kin\n")
    with pytest.raises(PdlRuntimeError) as info:
        _run(Planar2RArm, src)
    assert info.value.message.startswith("POS_TO_JNTP: unreachable position: (2000.0, 0.0)")
    assert (info.value.span.line, info.value.span.col) == (4, 3)


def test_a_port_without_kinematics_is_not_supported():
    src = ("PROGRAM kin\nVAR p : POSITION\nBEGIN\n  JNTP_TO_POS({1, 2}, p)\nEND kin\n")
    with pytest.raises(PdlUnsupportedError) as info:
        _run(FakeArm, src)
    assert info.value.message == ("not supported in vrc: JNTP_TO_POS (the arm port provides "
                                  "no fk())")


def test_fk_receives_the_arm_of_the_joint_position():
    seen = []

    class Recording(Planar2RArm):
        def fk(self, jnt, arm, tool, uframe):
            seen.append(arm)
            return super().fk(jnt, arm, tool, uframe)

    src = ("PROGRAM kin\nVAR p : POSITION\n  j : JOINTPOS\nBEGIN\n  j := ARM_JNTP(2)\n"
           "  JNTP_TO_POS(j, p)\nEND kin\n")
    _run(Recording, src)
    assert seen == [2]
