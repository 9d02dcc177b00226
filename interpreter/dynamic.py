"""System variables computed when read, from the controller's state (DYNAMIC_SYSVARS).

``$SYS_STATE`` is the control unit's state word (:attr:`Runtime.sys_state`); the arm's data
come from the arm port's optional ``arm_data(arm) -> ArmData`` (units: degrees, mm for linear
joints). ``$ARM_DATA[n]`` and ``$CRNT_DATA[n]`` are records with the fields real programs read
(``A_ALONG_2D``: row 2 is 1 for a linear joint; ``MOVE_STATE``: > 0 while the arm moves).
"""

from __future__ import annotations

from vrc.interpreter.errors import PdlUnsupportedError, Span
from vrc.interpreter.values import PdlArray, PdlRecord

#: joints every per-joint system array has (PDL2 arms have up to 10 axes)
MAX_AXES = 10


def _arm_data(rt, span: Span):
    fn = getattr(rt.arm, "arm_data", None)
    if fn is None:
        raise PdlUnsupportedError("not supported in vrc: arm data on this arm port", span)
    return fn(1)


def dynamic_value(rt, name: str, run, span: Span):
    if name == "$SYS_STATE":
        v = rt.sys_state & 0xFFFFFFFF
        return v - (1 << 32) if v & 0x80000000 else v
    if name == "$NET_L":
        address = getattr(rt.devices, "local_address", "127.0.0.1")
        return PdlArray((4,), [address, "", "", ""])
    data = _arm_data(rt, span)
    n = data.dof
    if name in ("$NUM_JNT_AXES", "$LAST_JNT_AXIS"):
        return n
    if name == "$JNT_MASK":
        return (1 << n) - 1
    if name in ("$STRK_END_N", "$STRK_END_P"):
        values = data.lower if name == "$STRK_END_N" else data.upper
        return PdlArray((MAX_AXES,), [float(v) for v in values] + [0.0] * (MAX_AXES - n))
    if name == "$ARM_DATA":
        along = [0] * MAX_AXES + [1 if lin else 0 for lin in data.linear] + [0] * (MAX_AXES - n)
        rec = PdlRecord("ARM_DATA", {"A_ALONG_2D": PdlArray((2, MAX_AXES), along)})
        return PdlArray((1,), [rec])
    if name == "$CRNT_DATA":
        moving = getattr(rt.arm, "is_moving", None)
        state = 1 if moving is not None and moving(1) else 0
        return PdlArray((1,), [PdlRecord("CRNT_DATA", {"MOVE_STATE": state})])
    raise PdlUnsupportedError(f"not supported in vrc: system variable {name}", span)
