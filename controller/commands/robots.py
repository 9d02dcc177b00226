"""`vrc robots [--json]`: the built-in robots with DOF, reach, payload and parameter source."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vrc.controller.errors import UsageError

HELP = ("list the built-in robots (DOF, reach, payload, source), validate robot files, or "
        "'export-urdf NAME' a URDF")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="*", metavar="FILE.toml",
                        help="robot description files to validate and list instead; or "
                             "'export-urdf NAME|FILE.toml' to print (or -o write) its URDF")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("-o", "--output", type=Path, metavar="FILE.urdf",
                        help="export-urdf: write the URDF here instead of standard output")


def _export_urdf(args: argparse.Namespace) -> int:
    from vrc.controller.model import load_robot
    from vrc.controller.model.urdf import robot_urdf

    if len(args.files) != 2:
        raise UsageError("usage: vrc robots export-urdf NAME|FILE.toml [-o FILE.urdf]")
    text = robot_urdf(load_robot(args.files[1]))
    if args.output is None:
        sys.stdout.write(text)
        return 0
    try:
        args.output.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"-o: cannot write {args.output}: {exc.strerror}") from None
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


def execute(args: argparse.Namespace) -> int:
    if args.files and args.files[0] == "export-urdf":
        return _export_urdf(args)
    if args.output is not None:
        raise UsageError("-o/--output goes with export-urdf")
    from vrc.controller.model import DEFAULT_ROBOT, builtin_names, load_robot

    rows = []
    for name in args.files or builtin_names(closed_chains=True):
        robot = load_robot(name)
        spec = robot.spec
        rows.append({
            "name": robot.name,
            "default": robot.name == DEFAULT_ROBOT and not args.files,
            "dof": robot.dof,
            "reach_m": round(robot.reach(), 3),
            "payload_kg": spec.nominal_payload,
            "ik": robot.kinematic_class,
            "illustrative": spec.illustrative,
            "description": spec.description,
            "source": spec.source,
        })
    if args.json:
        print(json.dumps({"robots": rows}, indent=2))
        return 0
    print(f"{'robot':<12} {'dof':>3} {'reach':>7} {'payload':>8}  {'IK':<11} source")
    for r in rows:
        mark = " (default)" if r["default"] else ""
        kind = " [illustrative]" if r["illustrative"] else ""
        print(f"{r['name']:<12} {r['dof']:>3} {r['reach_m']:>6.2f}m {r['payload_kg']:>6.1f}kg"
              f"  {r['ik']:<11} {r['source']}{kind}{mark}")
    return 0
