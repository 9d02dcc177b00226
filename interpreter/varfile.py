"""Variable files: the saved values of a program's variables (``name.var``, TOML).

The layout is documented in ``interpreter/VARFILE.md``: one table per variable, named like the
variable, with its ``type`` (as declared, e.g. ``"POSITION"``, ``"STRING[20]"``,
``"ARRAY[2, 3] OF INTEGER"``, a record type name) and its ``value``::

    [home]
    type = "POSITION"
    value = { x = 450.0, y = -150.0, z = 800.0, a = 0.0, e = 180.0, r = 0.0, cnfg = "" }

Values are in PDL2 units (mm, degrees). Loading validates everything against the program's
declarations before applying anything: a malformed file, an undeclared or NOSAVE variable, a
type that differs from the declaration or a value that does not fit raises
:class:`~interpreter.errors.VarFileError` naming the file, the variable, the field and the
value (the span points at the variable's table in the file).
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

from vrc.interpreter.errors import PdlRuntimeError, Span, VarFileError
from vrc.interpreter.values import UNINIT, JointPos, PdlArray, PdlRecord, Position, Vector

INT_MIN, INT_MAX = -(2**31), 2**31 - 1
_POS_KEYS = ("x", "y", "z", "a", "e", "r")
_STORABLE = frozenset({"INTEGER", "REAL", "BOOLEAN", "STRING", "POSITION", "JOINTPOS", "VECTOR",
                       "ARRAY", "RECORD"})


class _Bad(Exception):
    """A value does not match its type: ``field`` (dotted path) and the reason."""

    def __init__(self, field: str, reason: str, value):
        super().__init__(reason)
        self.field, self.reason, self.value = field, reason, value


# ------------------------------------------------------------------ public API


def load_varfile(path: str | Path, runtime, program_name: str) -> list[str]:
    """Apply the values of variable file ``path`` to loaded program ``program_name``.

    Works for a program loaded (``runtime.load``) but not yet activated. All entries are
    validated first; on any error nothing is applied. Returns the (upper-case) names set.
    Raises :class:`VarFileError`.
    """
    path = Path(path)
    file = str(path)
    cp = _program(runtime, program_name, file)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise VarFileError(f"cannot read variable file: {exc.strerror}",
                           Span(file, 0, 0, 0, 0)) from None
    except UnicodeDecodeError as exc:
        raise VarFileError(f"variable file is not UTF-8 text ({exc.reason})",
                           Span(file, 1, 1, 1, 2)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise VarFileError(f"malformed TOML: {exc}", _toml_span(file, str(exc))) from None
    decls = {v.name.upper(): v for v in cp.node.vars}
    staged: list[tuple[str, object]] = []
    for name, entry in data.items():
        key = name.upper()
        span = _table_span(file, text, name)
        decl = decls.get(key)
        if decl is None:
            raise VarFileError(f"variable {name} is not declared in program {cp.name}", span)
        if decl.nosave:
            raise VarFileError(f"variable {name} is NOSAVE and cannot be loaded from a file",
                               span)
        if decl.exported_from is not None and decl.exported_from.upper() != cp.name.upper():
            raise VarFileError(f"variable {name} belongs to program {decl.exported_from}; it is "
                               "saved in that program's variable file", span)
        if not isinstance(entry, dict):
            raise VarFileError(f"variable {name}: expected a table with 'type' and 'value', got "
                               f"{_show(entry)}", span)
        unknown = sorted(set(entry) - {"type", "value"})
        if unknown:
            raise VarFileError(f"variable {name}: unknown field '{unknown[0]}'", span)
        t = cp.var_types[key]
        declared = type_text(t)
        if "type" not in entry:
            raise VarFileError(f"variable {name}: field 'type' is missing (declared {declared})",
                               span)
        given = entry["type"]
        if not isinstance(given, str) or not _same_type(given, declared):
            raise VarFileError(f"variable {name}: field 'type' is {_show(given)} but {name} is "
                               f"declared {declared}", span)
        if "value" not in entry:
            raise VarFileError(f"variable {name}: field 'value' is missing", span)
        try:
            value = decode(t, entry["value"], "value")
        except _Bad as bad:
            raise VarFileError(f"variable {name}: field '{bad.field}': {bad.reason}, got "
                               f"{_show(bad.value)}", span) from None
        staged.append((key, value))
    for key, value in staged:
        cp.cells[key].v = value
    return [k for k, _ in staged]


def save_varfile(path: str | Path, runtime, program_name: str) -> list[str]:
    """Write every initialized, non-NOSAVE variable owned by ``program_name`` to ``path``.

    Variables EXPORTED FROM another program belong to that program's file and are skipped,
    as are types a file cannot hold (SEMAPHORE, PATH, XTNDPOS). Returns the names written.
    Raises :class:`VarFileError` when the file cannot be written.
    """
    path = Path(path)
    cp = _program(runtime, program_name, str(path))
    out = [f"# vrc variable file of program {cp.node.name} (format: interpreter/VARFILE.md)",
           "# positions in mm and degrees (Z-Y-Z Euler a, e, r); joint values in degrees", ""]
    written = []
    for decl in cp.node.vars:
        key = decl.name.upper()
        if decl.nosave or (decl.exported_from is not None
                           and decl.exported_from.upper() != cp.name.upper()):
            continue
        t = cp.var_types[key]
        v = cp.cells[key].v
        if v is UNINIT or not _storable(t):
            continue
        out += [f"[{decl.name}]", f"type = {_toml(type_text(t))}",
                f"value = {_toml(encode(v))}", ""]
        written.append(key)
    try:
        path.write_text("\n".join(out), encoding="utf-8")
    except OSError as exc:
        raise VarFileError(f"cannot write variable file: {exc.strerror}",
                           Span(str(path), 0, 0, 0, 0)) from None
    return written


def set_variable(runtime, program_name: str, var_name: str, value) -> None:
    """Assign a PDL2 value (int, float, bool, str, Position, JointPos, Vector, PdlArray,
    PdlRecord) to a variable of a loaded program, with the checks of an assignment (type,
    STRING length, 32-bit range). Raises :class:`~interpreter.errors.PdlRuntimeError`."""
    cp = _program(runtime, program_name, "<pendant>", error=PdlRuntimeError)
    key = var_name.upper()
    decl = next((v for v in cp.node.vars if v.name.upper() == key), None)
    if decl is None:
        raise PdlRuntimeError(f"variable {var_name} is not declared in program {cp.name}",
                              Span("<pendant>", 0, 0, 0, 0))
    if type(value) is int and not INT_MIN <= value <= INT_MAX:
        raise PdlRuntimeError(f"{var_name} := {value}: integer overflow", decl.span)
    cp.cells[key].v = cp.var_types[key].coerce(value, decl.span)


def get_variable(runtime, program_name: str, var_name: str):
    """The present value (a copy) of a variable of a loaded program; None if uninitialized.

    Raises :class:`~interpreter.errors.PdlRuntimeError` for an undeclared name.
    """
    cp = _program(runtime, program_name, "<pendant>", error=PdlRuntimeError)
    cell = cp.cells.get(var_name.upper())
    if cell is None:
        raise PdlRuntimeError(f"variable {var_name} is not declared in program {cp.name}",
                              Span("<pendant>", 0, 0, 0, 0))
    v = cell.v
    if v is UNINIT:
        return None
    return v.copy() if isinstance(v, PdlArray | PdlRecord) else v


# ------------------------------------------------------------------ types


def type_text(t) -> str:
    """The declared type as written in a variable file (``STRING[20]``, ``ARRAY[2] OF REAL``)."""
    if t.kind == "STRING":
        return f"STRING[{t.size}]" if t.size is not None else "STRING"
    if t.kind == "ARRAY":
        return f"ARRAY[{', '.join(map(str, t.dims))}] OF {type_text(t.elem)}"
    if t.kind == "RECORD":
        return t.rec
    return t.kind


def _same_type(given: str, declared: str) -> bool:
    return re.sub(r"\s+", "", given).upper() == re.sub(r"\s+", "", declared).upper()


def _storable(t) -> bool:
    if t.kind == "ARRAY":
        return _storable(t.elem)
    if t.kind == "RECORD":
        return all(_storable(f) for f in t.fields.values())
    return t.kind in _STORABLE


# ------------------------------------------------------------------ values


def decode(t, raw, field: str):
    """A TOML value -> the PDL2 value of declared type ``t``; raises :class:`_Bad`."""
    k = t.kind
    if k == "INTEGER":
        if type(raw) is not int:
            raise _Bad(field, "expected an INTEGER", raw)
        if not INT_MIN <= raw <= INT_MAX:
            raise _Bad(field, "INTEGER out of the 32-bit range", raw)
        return raw
    if k == "REAL":
        if type(raw) not in (int, float):
            raise _Bad(field, "expected a REAL", raw)
        return float(raw)
    if k == "BOOLEAN":
        if type(raw) is not bool:
            raise _Bad(field, "expected a BOOLEAN (true or false)", raw)
        return raw
    if k == "STRING":
        if type(raw) is not str:
            raise _Bad(field, "expected a STRING", raw)
        if t.size is not None and len(raw) > t.size:
            raise _Bad(field, f"string of length {len(raw)} does not fit in STRING[{t.size}]",
                       raw)
        try:
            raw.encode("latin-1")
        except UnicodeEncodeError:
            raise _Bad(field, "PDL2 strings are Latin-1", raw) from None
        return raw
    if k == "POSITION":
        if not isinstance(raw, dict):
            raise _Bad(field, "expected a POSITION table {x, y, z, a, e, r, cnfg}", raw)
        extra = sorted(set(raw) - {*_POS_KEYS, "cnfg"})
        if extra:
            raise _Bad(f"{field}.{extra[0]}", "not a POSITION field", raw[extra[0]])
        nums = []
        for c in _POS_KEYS:
            if c not in raw:
                raise _Bad(f"{field}.{c}", "missing", raw)
            nums.append(_number(raw[c], f"{field}.{c}"))
        cnfg = raw.get("cnfg", "")
        if type(cnfg) is not str:
            raise _Bad(f"{field}.cnfg", "expected a configuration STRING", cnfg)
        return Position(*nums, cnfg)
    if k == "JOINTPOS":
        arm = 1
        if isinstance(raw, dict):
            extra = sorted(set(raw) - {"joints", "arm"})
            if extra or "joints" not in raw:
                raise _Bad(field, "expected an array of joint values or {joints, arm}", raw)
            arm = raw.get("arm", 1)
            if type(arm) is not int or not 1 <= arm <= 4:
                raise _Bad(f"{field}.arm", "expected an arm number 1..4", arm)
            raw, field = raw["joints"], f"{field}.joints"
        if not isinstance(raw, list) or not 1 <= len(raw) <= 12:
            raise _Bad(field, "expected an array of 1 to 12 joint values (degrees)", raw)
        return JointPos(tuple(_number(x, f"{field}[{i + 1}]") for i, x in enumerate(raw)), arm)
    if k == "VECTOR":
        if not isinstance(raw, list) or len(raw) != 3:
            raise _Bad(field, "expected a VECTOR [x, y, z] (mm)", raw)
        return Vector(*(_number(x, f"{field}[{i + 1}]") for i, x in enumerate(raw)))
    if k == "ARRAY":
        items: list = []
        _decode_dims(t, raw, field, 0, items)
        return PdlArray(t.dims, items)
    if k == "RECORD":
        if not isinstance(raw, dict):
            raise _Bad(field, f"expected a {t.rec} table of fields", raw)
        extra = sorted(set(map(str.upper, raw)) - set(t.fields))
        if extra:
            raise _Bad(f"{field}.{extra[0].lower()}", f"{t.rec} has no such field", raw)
        given = {name.upper(): v for name, v in raw.items()}
        fields = {}
        for name, ft in t.fields.items():
            sub = given.get(name)
            sub_field = f"{field}.{name.lower()}"
            fields[name] = _element(ft, sub, sub_field) if sub is not None else ft.initial()
        return PdlRecord(t.rec, fields)
    raise _Bad(field, f"a {k} cannot be stored in a variable file", raw)


def _decode_dims(t, raw, field, depth, items) -> None:
    n = t.dims[depth]
    if not isinstance(raw, list) or len(raw) != n:
        raise _Bad(field, f"expected an array of {n} elements", raw)
    for i, x in enumerate(raw):
        sub = f"{field}[{i + 1}]"
        if depth + 1 < len(t.dims):
            _decode_dims(t, x, sub, depth + 1, items)
        else:
            items.append(_element(t.elem, x, sub))


def _element(t, raw, field):
    # An empty table {} stands for an uninitialized element or field (TOML has no null).
    if isinstance(raw, dict) and not raw and t.kind not in ("RECORD",):
        return t.initial()
    return decode(t, raw, field)


def _number(x, field: str) -> float:
    if type(x) not in (int, float) or not math.isfinite(x):
        raise _Bad(field, "expected a finite number", x)
    return float(x)


def encode(v):
    """A PDL2 value -> its TOML value (see VARFILE.md); ``{}`` for an uninitialized element."""
    if v is UNINIT:
        return {}
    if isinstance(v, bool | int | float | str):
        return v
    if isinstance(v, Position):
        return {"x": v.x, "y": v.y, "z": v.z, "a": v.a, "e": v.e, "r": v.r, "cnfg": v.cnfg}
    if isinstance(v, JointPos):
        joints = [float(x) for x in v.values]
        return joints if v.arm == 1 else {"joints": joints, "arm": v.arm}
    if isinstance(v, Vector):
        return [v.x, v.y, v.z]
    if isinstance(v, PdlArray):
        flat = [encode(x) for x in v.items]
        for n in reversed(v.dims[1:]):
            flat = [flat[i:i + n] for i in range(0, len(flat), n)]
        return flat
    if isinstance(v, PdlRecord):
        return {k.lower(): encode(x) for k, x in v.fields.items()}
    raise TypeError(f"cannot encode {type(v).__name__}")  # pragma: no cover - checked by caller


def _toml(v) -> str:
    """TOML text of an encoded value (inline tables and arrays only)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)  # shortest round-trip text; 'inf'/'nan' are TOML too
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }" if v else "{}"


# ------------------------------------------------------------------ helpers


def _program(runtime, program_name: str, file: str, error=VarFileError):
    cp = runtime.compiled.get(program_name.upper())
    if cp is None:
        raise error(f"program {program_name} is not loaded", Span(file, 0, 0, 0, 0))
    return cp


def _show(v) -> str:
    try:
        text = _toml(v)
    except (TypeError, AttributeError):
        text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def _table_span(file: str, text: str, name: str) -> Span:
    m = re.search(rf"^[ \t]*\[[ \t]*\"?{re.escape(name)}\"?[ \t]*\]", text, re.M)
    if m is None:
        return Span(file, 1, 1, 1, 2)
    line = text.count("\n", 0, m.start()) + 1
    col = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1
    return Span(file, line, col, line, col + len(m.group(0).strip()))


def _toml_span(file: str, message: str) -> Span:
    m = re.search(r"at line (\d+), column (\d+)", message)
    if m is None:
        return Span(file, 1, 1, 1, 2)
    line, col = int(m.group(1)), int(m.group(2))
    return Span(file, line, col, line, col + 1)
