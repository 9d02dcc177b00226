"""`vrc check`: diagnostics with source line and caret, exit codes, variable-file validation."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from vrc.controller.cli import main

GOLDEN = Path(__file__).parent / "golden"


def test_clean_program_with_its_variable_file(tmp_path, capsys):
    shutil.copy(GOLDEN / "pack.pdl", tmp_path)
    shutil.copy(GOLDEN / "pack.var", tmp_path)
    assert main(["check", str(tmp_path / "pack.pdl")]) == 0
    assert capsys.readouterr().out == ""


def test_bad_variable_file_is_an_error_rendered_against_the_var_file(tmp_path, capsys):
    shutil.copy(GOLDEN / "pack.pdl", tmp_path)
    text = (GOLDEN / "pack.var").read_text().replace("x = 300.0", 'x = "far"')
    (tmp_path / "pack.var").write_text(text)
    assert main(["check", str(tmp_path / "pack.pdl")]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out == [
        f"{tmp_path / 'pack.var'}:16:1: error: variable discard: field 'value.x': expected a "
        'finite number, got "far"', "  [discard]", "  ^^^^^^^^^"]
    assert main(["check", "--no-var", str(tmp_path / "pack.pdl")]) == 0
    capsys.readouterr()
    assert main(["check", "--json", str(tmp_path / "pack.pdl")]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["errors"] == 1
    [diag] = report["files"][str(tmp_path / "pack.pdl")]
    assert (diag["file"], diag["line"], diag["col"]) == (str(tmp_path / "pack.var"), 16, 1)


def test_program_error_with_caret(tmp_path, capsys):
    src = tmp_path / "t.pdl"
    src.write_text("PROGRAM t\nVAR i : INTEGER\nBEGIN\n  i := 'x'\nEND t\n")
    assert main(["check", str(src)]) == 1
    assert capsys.readouterr().out.splitlines() == [
        f"{src}:4:8: error: cannot assign STRING to INTEGER", "    i := 'x'", "         ^^^"]
