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



def __getattr__(name: str) -> str:
    # ``__version__`` on first use: importlib.metadata costs every `vrc` start tens of ms
    if name != "__version__":
        raise AttributeError(f"module 'vrc' has no attribute {name!r}")
    from importlib import metadata

    try:
        version = metadata.version("vrc")
    except metadata.PackageNotFoundError:  # running from a tree that was never installed
        version = "0+unknown"
    globals()["__version__"] = version
    return version
