"""vrc, a virtual robot controller: PDL2 interpreter, motion planner, servo layer, CiA 402 drives.

This folder is the installed top-level package ``vrc``; the four parts of the design are its
sub-packages, each kept in its own top-level folder of the repository and mapped here by
``pyproject.toml`` (``[tool.setuptools] package-dir``):

- :mod:`vrc.interpreter` (``interpreter/``): PDL2 parser, checker and stepped runtime;
- :mod:`vrc.planner` (``planner/``): motion laws, paths, blending, dynamic scaling;
- :mod:`vrc.drives` (``drives/``): emulated CiA 402 drives, motor loops, plant, lock-step bus;
- :mod:`vrc.controller` (``controller/``): the control unit that composes them, and the CLI.

``python -m vrc`` runs the command line.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("vrc")
except _metadata.PackageNotFoundError:  # running from a tree that was never installed
    __version__ = "0+unknown"
