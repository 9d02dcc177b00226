"""The line formats of the golden expectation files (tests/interpreter/golden/README.md).

``name.requests``: one line per arm-port call, in order::

    0.010 MOVE LINEAR TO POS(100.0, 0.0, 500.0, 0.0, 90.0, 0.0, '') ADVANCE arm=1 ...
    1.230 HAND 1 OPEN arm=1

``name.io``: one line per program write of a port: ``0.010 $DOUT[7] := TRUE``.
Times are the virtual time of the step, in s with 3 decimals.
"""

from __future__ import annotations

from vrc.interpreter.ports import MoveRequest
from vrc.interpreter.values import format_value


def request_line(t: float, call) -> str:
    """One line of a ``.requests`` file for a FakeArm timeline entry."""
    if not isinstance(call, MoveRequest):
        arm, hand, action = call
        return f"{t:.3f} HAND {hand} {action} arm={arm}"
    r = call
    words = [f"{t:.3f}", "MOVEFLY" if r.fly else "MOVE", str(r.interpolation), str(r.kind)]
    target = r.target
    path = isinstance(target, tuple)  # MOVE ALONG: the path's nodes
    words.append(f"<{len(target)} nodes>" if path else format_value(target))
    if r.via is not None:
        words += ["VIA", format_value(r.via)]
    if r.by is not None:
        words += ["BY", format_value(r.by)]
    if r.frame is not None:
        words += ["IN", r.frame]
    if r.advance:
        words.append("ADVANCE")
    v = r.vars
    words += [f"arm={r.arm}", f"program={r.program}", f"line={r.span.line}",
              f"lin_spd={format_value(v.lin_spd)}", f"ovr={format_value(v.ovr)}",
              f"term={v.term_type}", f"fly={v.fly_type}:{v.fly_per}"]
    if r.conditions:
        words.append("conds=" + ",".join(f"{c.number}:{c.event}:{format_value(c.value)}"
                                         for c in r.conditions))
    return " ".join(words)


def io_line(entry) -> str:
    """One line of a ``.io`` file for a FakeIo trace entry (time, port, index, value)."""
    t, port, index, value = entry
    return f"{t:.3f} {port}[{index}] := {format_value(value)}"
