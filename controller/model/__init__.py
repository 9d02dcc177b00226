"""Robot model: description files, kinematics and dynamics on Pinocchio.

Entry point: :func:`load_robot` (a built-in name or a path to a TOML file).
"""

from __future__ import annotations

import copy
from functools import lru_cache
from pathlib import Path

from vrc.controller.errors import RobotFileError, UnreachableError
from vrc.controller.model.robot import Gains, Robot
from vrc.controller.model.spec import RobotSpec, parse_robot_data, parse_robot_file

__all__ = ["BUILTIN_DIR", "DEFAULT_ROBOT", "Gains", "Robot", "RobotSpec", "UnreachableError",
           "builtin_names", "load_robot", "load_spec"]

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "robots"
DEFAULT_ROBOT = "puma560"


def builtin_names(closed_chains: bool = False) -> list[str]:
    """Names of the built-in serial robots (files in ``controller/robots``); with
    ``closed_chains`` also the parallel ones (``kind = "fivebar"``)."""
    names = []
    for p in sorted(BUILTIN_DIR.glob("*.toml")):
        if closed_chains or not _is_closed_chain(p):
            names.append(p.stem)
    return names


def _is_closed_chain(path: Path) -> bool:
    import tomllib

    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False
    robot = data.get("robot")
    return isinstance(robot, dict) and robot.get("kind") == "fivebar"


def _stamp(path: Path) -> tuple[int, int]:
    """The version of a file the caches below are keyed on: modification time ns, size."""
    st = path.stat()
    return st.st_mtime_ns, st.st_size


@lru_cache(maxsize=32)
def _file_data(path: str, stamp: tuple[int, int]) -> dict | None:
    """The TOML of the robot file ``path`` (resolved), parsed once per process and version
    (``stamp``): the kind check and the spec share it (None: not readable as TOML; the
    parsers say why). Shared: read only."""
    del stamp  # part of the cache key only
    import tomllib

    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None


@lru_cache(maxsize=32)
def _spec_from_file(path: str, stamp: tuple[int, int]) -> RobotSpec:
    data = _file_data(path, stamp)
    if data is None:
        return parse_robot_file(path)  # (raises, naming the reason)
    return parse_robot_data(data, path)


def load_spec(name_or_path: str | Path) -> RobotSpec:
    """The validated :class:`RobotSpec` of a built-in name or a TOML file path."""
    text = str(name_or_path)
    path = Path(text)
    if path.suffix != ".toml" and "/" not in text and "\\" not in text:
        path = BUILTIN_DIR / f"{text}.toml"
        if not path.is_file():
            raise RobotFileError(f"unknown robot {text!r} (built-in: "
                                 f"{', '.join(builtin_names(True))};"
                                 " or give a path to a .toml robot file)")
    if not path.is_file():
        raise RobotFileError(f"{path}: robot file not found")
    return _spec_from_file(str(path.resolve()), _stamp(path))


def load_robot(name_or_path: str | Path) -> Robot:
    """A :class:`Robot` from a built-in name (``puma560``, ``planar2r``, ``industrial6``) or a
    path to a robot description file; raises :class:`RobotFileError` naming file, field, value.
    A file whose ``[robot] kind`` is ``"fivebar"`` gives a :class:`~.fivebar.FiveBar`."""
    path = _path_of(name_or_path)
    if path is not None:
        try:
            data = _file_data(str(path.resolve()), _stamp(path))
        except OSError:
            data = None  # load_spec reports it
        if isinstance(data, dict) and isinstance(data.get("robot"), dict) \
                and data["robot"].get("kind") == "fivebar":
            from vrc.controller.model.fivebar import load_fivebar

            return load_fivebar(path, copy.deepcopy(data))  # (its own copy of the shared data)
    return Robot(load_spec(name_or_path))


def _path_of(name_or_path: str | Path) -> Path | None:
    text = str(name_or_path)
    path = Path(text)
    if path.suffix != ".toml" and "/" not in text and "\\" not in text:
        path = BUILTIN_DIR / f"{text}.toml"
    return path if path.is_file() else None
