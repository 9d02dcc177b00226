"""`vrc robots [--json]`: the built-in robots with DOF, reach, payload and parameter source."""

from __future__ import annotations

import argparse
import json

HELP = "list the built-in robots (DOF, reach, payload, source), or validate robot files"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="*", metavar="FILE.toml",
                        help="robot description files to validate and list instead")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def execute(args: argparse.Namespace) -> int:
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
