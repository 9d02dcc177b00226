"""Robot files are parsed once per process and file version: the five-bar check and the spec
share one parse, an edited file is read again."""

from __future__ import annotations

import os
import tomllib

from vrc.controller import model
from vrc.controller.model import BUILTIN_DIR, load_robot
from vrc.controller.model.fivebar import FiveBar


def _counting(monkeypatch):
    calls = []
    real = tomllib.loads

    def loads(text, **kw):
        calls.append(len(text))
        return real(text, **kw)

    monkeypatch.setattr(tomllib, "loads", loads)
    model._file_data.cache_clear()
    model._spec_from_file.cache_clear()
    return calls


def test_a_robot_file_is_parsed_once(monkeypatch):
    calls = _counting(monkeypatch)
    first = load_robot("puma560")
    assert len(calls) == 1
    second = load_robot("puma560")
    assert len(calls) == 1  # (the process's parse)
    assert first is not second and first.spec is second.spec


def test_an_edited_robot_file_is_read_again(monkeypatch, tmp_path):
    calls = _counting(monkeypatch)
    path = tmp_path / "arm.toml"
    text = (BUILTIN_DIR / "planar2r.toml").read_text(encoding="utf-8")
    path.write_text(text, encoding="utf-8")
    assert load_robot(path).spec.name == "planar2r"
    path.write_text(text.replace('name = "planar2r"', 'name = "edited2r"'), encoding="utf-8")
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    assert load_robot(path).spec.name == "edited2r"
    assert len(calls) == 2


def test_the_five_bar_gets_its_own_copy_of_the_parsed_file(monkeypatch):
    calls = _counting(monkeypatch)
    a = load_robot("fivebar")
    b = load_robot("fivebar")
    assert isinstance(a, FiveBar) and isinstance(b, FiveBar)
    assert len(calls) == 1
    shared = model._file_data(str((BUILTIN_DIR / "fivebar.toml").resolve()),
                              model._stamp(BUILTIN_DIR / "fivebar.toml"))
    assert shared == tomllib.loads((BUILTIN_DIR / "fivebar.toml").read_text(encoding="utf-8"))
