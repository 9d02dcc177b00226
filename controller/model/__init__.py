"""Robot model: description files, kinematics and dynamics on Pinocchio.

Entry point: :func:`load_robot` (a built-in name or a path to a TOML file).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from vrc.controller.errors import RobotFileError, UnreachableError
from vrc.controller.model.robot import Gains, Robot
from vrc.controller.model.spec import RobotSpec, parse_robot_file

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


@lru_cache(maxsize=32)
def _spec_from_file(path: str, mtime: float) -> RobotSpec:
    del mtime  # part of the cache key only
    return parse_robot_file(path)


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
    return _spec_from_file(str(path.resolve()), path.stat().st_mtime)


def load_robot(name_or_path: str | Path) -> Robot:
    """A :class:`Robot` from a built-in name (``puma560``, ``planar2r``, ``industrial6``) or a
    path to a robot description file; raises :class:`RobotFileError` naming file, field, value.
    A file whose ``[robot] kind`` is ``"fivebar"`` gives a :class:`~.fivebar.FiveBar`."""
    path = _path_of(name_or_path)
    if path is not None:
        import tomllib

        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            data = None  # load_spec reports it
        if isinstance(data, dict) and isinstance(data.get("robot"), dict) \
                and data["robot"].get("kind") == "fivebar":
            from vrc.controller.model.fivebar import load_fivebar

            return load_fivebar(path, data)
    return Robot(load_spec(name_or_path))


def _path_of(name_or_path: str | Path) -> Path | None:
    text = str(name_or_path)
    path = Path(text)
    if path.suffix != ".toml" and "/" not in text and "\\" not in text:
        path = BUILTIN_DIR / f"{text}.toml"
    return path if path.is_file() else None
