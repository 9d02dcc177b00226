"""The Makefile's install rule: the strict editable install (a link tree) is redone when
pyproject.toml changes or a file of the package folders is added or removed — not when a file is
only edited (the links show edits) nor for caches.

The oracle is a copy of the real Makefile run by GNU make in a scratch tree whose ``.venv``
python is a stub that logs its arguments instead of installing: the log says when make
re-installed.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PARTS = ("controller", "drives", "interpreter", "planner")

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="no make")


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    shutil.copy(REPO / "Makefile", tmp_path / "Makefile")
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    for part in PARTS:
        (tmp_path / part).mkdir()
        (tmp_path / part / "__init__.py").write_text("")
    stub = tmp_path / ".venv" / "bin" / "python"
    stub.parent.mkdir(parents=True)
    stub.write_text('#!/bin/sh\necho "$*" >> "$(dirname "$0")/../calls"\n')
    stub.chmod(0o755)
    return tmp_path


def _installs(tree: Path) -> int:
    """Run the install target; how many installs the stub has logged in all."""
    subprocess.run(["make", "--no-print-directory", ".venv/.vrc-installed"], cwd=tree,
                   check=True, capture_output=True, timeout=60)
    calls = tree / ".venv" / "calls"
    lines = calls.read_text().splitlines() if calls.exists() else []
    assert all("install" in c and "editable_mode=strict" in c for c in lines), lines
    return len(lines)


def test_a_reinstall_exactly_when_the_set_of_files_changes(tree):
    assert _installs(tree) == 1  # fresh
    assert _installs(tree) == 1  # nothing changed
    (tree / "drives" / "__init__.py").write_text("x = 1\n")  # an edit: the link shows it
    assert _installs(tree) == 1
    cache = tree / "drives" / "__pycache__"
    cache.mkdir()
    (cache / "k.cpython-311.pyc").write_bytes(b"")
    (tree / "drives" / "k.nbi").write_bytes(b"")
    (tree / "drives" / ".k.swp").write_bytes(b"")
    assert _installs(tree) == 1  # caches and dot-files are not package files
    (tree / "interpreter" / "new.py").write_text("")
    assert _installs(tree) == 2  # added: it needs its link
    assert _installs(tree) == 2
    (tree / "interpreter" / "new.py").unlink()
    assert _installs(tree) == 3  # removed: its link must go
    (tree / "pyproject.toml").write_text("[project]\nname = 'y'\n")
    assert _installs(tree) == 4
