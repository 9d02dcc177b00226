"""Packaging: one import package `vrc` whose sub-packages are the repository's top-level folders.

The oracle is the tree itself: every folder with an ``__init__.py`` under the four mapped folders
must be listed in ``pyproject.toml`` (setuptools installs only what is listed), no code imports
the folders under their bare names (they are not importable once installed), and the installed
entry points resolve. The wheel itself is checked by ``.ci/wheel-check`` in a fresh venv.
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
PARTS = ("controller", "planner", "drives", "interpreter")


def _package_folders() -> set[str]:
    """Dotted `vrc.…` names of every package folder of the tree, by the pyproject mapping.

    A folder belongs to the mapping whose folder is its deepest ancestor (``vrc`` itself lives
    inside ``controller/``).
    """
    roots = {name: REPO / folder for name, folder in SETUPTOOLS["package-dir"].items()}

    def dotted(folder: Path) -> str:
        name, root = max(
            ((n, r) for n, r in roots.items() if folder.is_relative_to(r)),
            key=lambda item: len(item[1].parts),
        )
        return ".".join((name, *folder.relative_to(root).parts))

    return {dotted(init.parent) for root in roots.values() for init in root.rglob("__init__.py")}


def test_every_package_folder_is_listed_and_nothing_else():
    assert set(SETUPTOOLS["packages"]) == _package_folders()


def test_the_four_parts_are_mapped_under_vrc():
    mapping = SETUPTOOLS["package-dir"]
    assert {f"vrc.{p}": p for p in PARTS}.items() <= mapping.items()
    assert all(name == "vrc" or name.startswith("vrc.") for name in SETUPTOOLS["packages"])


def _imported_modules(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
    return out


def test_no_code_imports_a_part_by_its_bare_name():
    bare = []
    for folder in (*PARTS, "tests"):
        for path in (REPO / folder).rglob("*.py"):
            for line, module in _imported_modules(path):
                if module.split(".")[0] in PARTS:
                    bare.append(f"{path.relative_to(REPO)}:{line}: import {module}")
    assert bare == []


def test_entry_points_resolve_into_vrc():
    dist = metadata.distribution("vrc")
    points = {(ep.group, ep.name): ep for ep in dist.entry_points}
    assert points[("console_scripts", "vrc")].value.startswith("vrc.")
    assert points[("can.interface", "lockstep")].value.startswith("vrc.")
    for ep in points.values():
        assert callable(ep.load())


def test_python_dash_m_vrc_runs_the_command_line():
    done = subprocess.run(
        [sys.executable, "-m", "vrc", "--help"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and "usage: vrc" in done.stdout


def test_package_data_is_reachable_through_the_package():
    from importlib import resources

    assert resources.files("vrc.interpreter").joinpath("pdl2.lark").is_file()
    assert resources.files("vrc.drives").joinpath("cia402_servo.eds").is_file()
    assert resources.files("vrc.controller").joinpath("robots", "puma560.toml").is_file()
    assert importlib.import_module("vrc").__version__ == metadata.version("vrc")
