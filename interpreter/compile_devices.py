"""Device statements: WRITE, READ, OPEN FILE, CLOSE FILE (the logical units of the device
port, see :mod:`interpreter.ports`).
"""


from __future__ import annotations

from vrc.interpreter import ast as A
from vrc.interpreter.compile_base import (
    _int_of,
    _raiser,
    _unsupported,
)
from vrc.interpreter.sysvars import LUN_CRT, LUN_TP
from vrc.interpreter.values import format_value


class DeviceMixin:
    """Compiles the statements that reach logical units (console, pendant, files, sockets)."""

    def s_Write(self, s: A.Write, scope):
        lun = self.expr(s.lun, scope)
        items = []
        for it in s.items:
            if isinstance(it.expr, A.Name) and it.expr.name.upper() == "NL":
                items.append((None, None, None))
                continue
            items.append((self.expr(it.expr, scope),
                          self.expr(it.width, scope) if it.width is not None else None,
                          self.expr(it.prec, scope) if it.prec is not None else None))
        span = s.span

        def write(fr):
            out = []
            for val, width, prec in items:
                if val is None:
                    out.append("\n")
                    continue
                v = val(fr)
                if width is None:
                    out.append(format_value(v))
                    continue
                w = _int_of(width(fr), span)
                if prec is not None and isinstance(v, int | float) and not isinstance(v, bool):
                    out.append(f"{float(v):{w}.{_int_of(prec(fr), span)}f}")
                else:
                    out.append(f"{format_value(v):>{w}}")
            unit = lun(fr)
            if unit not in (LUN_CRT, LUN_TP):
                raise _unsupported(f"WRITE to logical unit {format_value(unit)}", span)
            fr.rt.write(unit, "".join(out))

        return False, write

    def s_Read(self, s, scope):
        return False, _raiser(_unsupported("READ", s.span))

    def s_OpenFile(self, s, scope):
        return False, _raiser(_unsupported("OPEN FILE", s.span))

    def s_CloseFile(self, s, scope):
        return False, _raiser(_unsupported("CLOSE FILE", s.span))
