"""`vrc bench [SECTION] [--json]`: median speed figures of the parts."""

from __future__ import annotations

import argparse

from vrc.controller.bench import SECTIONS, run_section
from vrc.controller.bench.report import dumps

HELP = "measure speed: " + ", ".join(SECTIONS) + " or all"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("section", nargs="?", default="all", choices=(*SECTIONS, "all"))
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (smoke test)")


def execute(args: argparse.Namespace) -> int:
    names = SECTIONS if args.section == "all" else (args.section,)
    reports = []
    for name in names:
        try:
            report = run_section(name, quick=args.quick)
        except ModuleNotFoundError as exc:
            if args.section != "all" or not (exc.name or "").startswith("vrc.controller.bench"):
                raise
            continue  # a section that is not built yet
        reports.append(report)
        if not args.json:
            print(report.to_text(), flush=True)
    if args.json:
        print(dumps(reports))
    return 0
