"""Variable files (interpreter/VARFILE.md): save -> load round trips, the documented layout
read by an independent TOML parser, validation errors, and the pendant's set/get."""

from __future__ import annotations

import tomllib

import pytest
from pdl_fakes import Clock, FakeArm, FakeIo
from vrc.interpreter.errors import PdlRuntimeError, VarFileError, render
from vrc.interpreter.parser import parse
from vrc.interpreter.runtime import Runtime
from vrc.interpreter.values import UNINIT, JointPos, PdlArray, Position, Vector
from vrc.interpreter.varfile import get_variable, load_varfile, save_varfile, set_variable

CELL = """PROGRAM cell
TYPE part_t = RECORD
  id : INTEGER
  name : STRING[8]
  at : POSITION
  ok : BOOLEAN
ENDRECORD
VAR
  home : POSITION
  jp : JOINTPOS
  count : INTEGER
  speed : REAL
  flag : BOOLEAN
  label : STRING[10]
  dir : VECTOR
  grid : ARRAY[2, 3] OF INTEGER
  stops : ARRAY[2] OF POSITION
  part : part_t
  scratch : INTEGER NOSAVE
  never : REAL
  s : SEMAPHORE
BEGIN
  home := POS(450, -150, 800, 0, 180, 0, 'S E')
  jp := {0, -90, 90.5, 0, 45, 1E-3}
  count := -2147483648
  speed := 0.1
  flag := TRUE
  label := 'it\\039s \\092 ok'
  dir := VEC(1, 2.5, -3)
  grid[1, 1] := 11
  grid[1, 3] := 13
  grid[2, 2] := 22
  stops[2] := POS(1, 2, 3, 4, 5, 6, '')
  part.id := 7
  part.name := 'gear'
  part.at := home
  scratch := 99
END cell
"""
NAMES = ["HOME", "JP", "COUNT", "SPEED", "FLAG", "LABEL", "DIR", "GRID", "STOPS", "PART"]


def _runtime(src: str = CELL, name: str = "cell.pdl") -> Runtime:
    clock = Clock()
    rt = Runtime(FakeArm(clock), FakeIo(clock))
    rt.load(parse(src, name))
    return rt


def _ran() -> Runtime:
    rt = _runtime()
    rt.activate("cell")
    rt.step(0.01)
    assert rt.idle
    return rt


def test_save_then_load_gives_equal_values(tmp_path):
    rt = _ran()
    path = tmp_path / "cell.var"
    assert save_varfile(path, rt, "cell") == NAMES  # not NOSAVE, not uninitialized, no SEMAPHORE
    fresh = _runtime()  # loaded, not activated
    assert load_varfile(path, fresh, "CELL") == NAMES
    old, new = rt.compiled["CELL"].cells, fresh.compiled["CELL"].cells
    for key in NAMES:
        assert new[key].v == old[key].v, key
    assert new["GRID"].v.items[1] is UNINIT  # an uninitialized element stays uninitialized
    assert new["SCRATCH"].v is UNINIT and new["NEVER"].v is UNINIT
    # saving the loaded program again gives the same text (stable format)
    again = tmp_path / "again.var"
    save_varfile(again, fresh, "cell")
    assert again.read_text() == path.read_text()


def test_saved_file_is_the_documented_toml_layout(tmp_path):
    path = tmp_path / "cell.var"
    save_varfile(path, _ran(), "cell")
    data = tomllib.loads(path.read_text(encoding="utf-8"))  # an independent reader
    assert data["home"] == {"type": "POSITION", "value": {
        "x": 450.0, "y": -150.0, "z": 800.0, "a": 0.0, "e": 180.0, "r": 0.0, "cnfg": "S E"}}
    assert data["jp"] == {"type": "JOINTPOS", "value": [0.0, -90.0, 90.5, 0.0, 45.0, 0.001]}
    assert data["count"] == {"type": "INTEGER", "value": -2147483648}
    assert data["label"] == {"type": "STRING[10]", "value": "it's \\ ok"}
    assert data["dir"]["value"] == [1.0, 2.5, -3.0]
    assert data["grid"] == {"type": "ARRAY[2, 3] OF INTEGER",
                            "value": [[11, {}, 13], [{}, 22, {}]]}
    assert data["stops"]["value"][0] == {}
    assert data["part"]["type"] == "PART_T"
    assert data["part"]["value"]["id"] == 7 and data["part"]["value"]["ok"] == {}
    assert "scratch" not in data and "never" not in data and "s" not in data


def test_hand_written_file_applies_before_the_run(tmp_path):
    src = ("PROGRAM pick\nVAR home : POSITION\n  n : INTEGER\n  w : ARRAY[2] OF REAL\nBEGIN\n"
           "  WRITE LUN_CRT (home.X, ' ', home.CNFG, ' ', n, ' ', w[2], NL)\nEND pick\n")
    path = tmp_path / "pick.var"
    path.write_text('[home]\ntype = "POSITION"\n'
                    'value = {x = 450.0, y = -150, z = 800.0, a = 0.0, e = 180.0, r = 0.0, '
                    'cnfg = "S"}\n\n[n]\ntype = "integer"\nvalue = 3\n\n'
                    '[w]\ntype = "ARRAY[2] OF REAL"\nvalue = [{}, 2]\n')
    rt = _runtime(src, "pick.pdl")
    load_varfile(path, rt, "pick")
    rt.activate("pick")
    rt.step(0.01)
    assert rt.console == ["450.0 S 3 2.0\n"]
    assert get_variable(rt, "pick", "home") == Position(450.0, -150.0, 800.0, 0.0, 180.0, 0.0,
                                                        "S")


HOME_T = '[home]\ntype = "POSITION"\n'
HOME_V = 'value = {x = 1, y = 2, z = 3, a = 0, e = 0, r = 0}\n'
BAD = [
    ("toml", '[home\ntype = 1\n', "malformed TOML", (1, None)),
    ("undeclared", '[ghost]\ntype = "INTEGER"\nvalue = 1\n',
     "variable ghost is not declared in program cell", (1, 1)),
    ("nosave", '[scratch]\ntype = "INTEGER"\nvalue = 1\n', "scratch is NOSAVE", (1, 1)),
    ("wrong_type", '[count]\ntype = "REAL"\nvalue = 1.5\n',
     "variable count: field 'type' is \"REAL\" but count is declared INTEGER", (1, 1)),
    ("no_type", '[count]\nvalue = 1\n', "variable count: field 'type' is missing", (1, 1)),
    ("no_value", HOME_T, "variable home: field 'value' is missing", (1, 1)),
    ("extra_key", HOME_T + HOME_V + "colour = 1\n", "unknown field 'colour'", (1, 1)),
    ("int_value", '\n\n[count]\ntype = "INTEGER"\nvalue = 1.5\n',
     "variable count: field 'value': expected an INTEGER, got 1.5", (3, 1)),
    ("int_range", '[count]\ntype = "INTEGER"\nvalue = 2147483648\n',
     "field 'value': INTEGER out of the 32-bit range, got 2147483648", (1, 1)),
    ("pos_missing", HOME_T + 'value = {x = 1, y = 2, z = 3, a = 0, e = 0}\n',
     "variable home: field 'value.r': missing", (1, 1)),
    ("pos_field", HOME_T + 'value = {x = "far", y = 2, z = 3, a = 0, e = 0, r = 0}\n',
     "field 'value.x': expected a finite number, got \"far\"", (1, 1)),
    ("pos_list", HOME_T + 'value = [1, 2, 3, 0, 0, 0]\n',
     "field 'value': expected a POSITION table {x, y, z, a, e, r, cnfg}, got [1, 2, 3, 0, 0, 0]",
     (1, 1)),
    ("string_len", '[label]\ntype = "STRING[10]"\nvalue = "much too long"\n',
     "does not fit in STRING[10], got \"much too long\"", (1, 1)),
    ("grid_shape", '[grid]\ntype = "ARRAY[2, 3] OF INTEGER"\nvalue = [[1, 2, 3], [4, 5]]\n',
     "variable grid: field 'value[2]': expected an array of 3 elements, got [4, 5]", (1, 1)),
    ("record_field", '[part]\ntype = "part_t"\nvalue = {id = 1, colour = "red"}\n',
     "variable part: field 'value.colour': PART_T has no such field", (1, 1)),
    ("record_type", '[part]\ntype = "part_t"\nvalue = {id = 1, ok = 3}\n',
     "field 'value.ok': expected a BOOLEAN (true or false), got 3", (1, 1)),
    ("vector", '[dir]\ntype = "VECTOR"\nvalue = [1, 2]\n',
     "field 'value': expected a VECTOR [x, y, z] (mm), got [1, 2]", (1, 1)),
    ("not_table", 'count = 3\n', "expected a table with 'type' and 'value', got 3", (1, 1)),
]


@pytest.mark.parametrize(("case", "text", "message", "where"), BAD, ids=[b[0] for b in BAD])
def test_bad_variable_file_names_file_variable_field_and_value(tmp_path, case, text, message,
                                                               where):
    path = tmp_path / "cell.var"
    # a valid first entry: nothing at all is applied when a later entry is bad
    speed = '[speed]\ntype = "REAL"\nvalue = 9.5\n\n'
    if case == "toml":
        path.write_text(text)
        offset = 0
    elif case == "not_table":  # a top-level key must precede every table
        path.write_text(text + "\n" + speed)
        offset = 0
    else:
        path.write_text(speed + text)
        offset = 4
    rt = _runtime()
    with pytest.raises(VarFileError) as info:
        load_varfile(path, rt, "cell")
    exc = info.value
    assert message in exc.message
    assert exc.span.file == str(path)
    line, col = where
    assert exc.span.line == line + offset
    if col is not None:
        assert exc.span.col == col
    assert render(exc, path.read_text()).startswith(f"{path}:{line + offset}:")
    assert rt.compiled["CELL"].cells["SPEED"].v is UNINIT


def test_missing_file_and_unloaded_program(tmp_path):
    rt = _runtime()
    with pytest.raises(VarFileError, match="cannot read variable file"):
        load_varfile(tmp_path / "none.var", rt, "cell")
    with pytest.raises(VarFileError, match="program other is not loaded"):
        load_varfile(tmp_path / "none.var", rt, "other")


def test_set_and_get_variable_for_the_pendant():
    rt = _runtime()
    assert get_variable(rt, "cell", "home") is None  # uninitialized
    p = Position(1.0, 2.0, 3.0, 10.0, 20.0, 30.0, "W")
    set_variable(rt, "cell", "HOME", p)
    assert get_variable(rt, "CELL", "home") == p
    set_variable(rt, "cell", "speed", 2)  # an INTEGER promotes to REAL
    assert get_variable(rt, "cell", "speed") == 2.0 and type(get_variable(rt, "cell", "speed"))
    set_variable(rt, "cell", "jp", JointPos((1.0, 2.0)))
    set_variable(rt, "cell", "dir", Vector(1.0, 0.0, 0.0))
    grid = get_variable(rt, "cell", "grid")
    assert isinstance(grid, PdlArray) and grid.dims == (2, 3)
    grid.items[0] = 5  # a copy: the program's array is unchanged
    assert rt.compiled["CELL"].cells["GRID"].v.items[0] is UNINIT
    with pytest.raises(PdlRuntimeError, match="cannot assign STRING to POSITION"):
        set_variable(rt, "cell", "home", "x")
    with pytest.raises(PdlRuntimeError, match="does not fit in STRING"):
        set_variable(rt, "cell", "label", "x" * 11)
    with pytest.raises(PdlRuntimeError, match="integer overflow"):
        set_variable(rt, "cell", "count", 2**31)
    with pytest.raises(PdlRuntimeError, match="not declared"):
        set_variable(rt, "cell", "ghost", 1)
    with pytest.raises(PdlRuntimeError, match="not declared"):
        get_variable(rt, "cell", "ghost")
