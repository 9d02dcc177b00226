"""`vrc servo`: track the reference joint trajectory with each servo law and print the error table.

The whole stack runs in lock-step: law → CANopen master → bus → emulated CiA 402 drives → plant
(DESIGN.md "Control modes"). The reference moves every axis out and back at ``--fraction`` of its
velocity and acceleration limits. With ``--mass-error`` a further computed-torque row uses a
controller model whose link masses are scaled by (1 + mass error) while the plant stays exact.
"""

from __future__ import annotations

import argparse
import json

from vrc.controller.commands.choices import LAWS
from vrc.controller.errors import UsageError

HELP = "servo-law tracking errors on the emulated drive bus (RMS / max joint error per law)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="puma560", help="robot name or TOML file")
    parser.add_argument(
        "--control", action="append", choices=LAWS, metavar="LAW",
        help="law(s) to run, repeatable (default all): %(choices)s",
    )
    parser.add_argument("--fraction", type=float, default=0.7,
                        help="fraction of the velocity/acceleration limits (default 0.7)")
    parser.add_argument("--mass-error", type=float, default=0.2,
                        help="extra computed-torque row with this model mass error (0: none)")
    parser.add_argument("--law", choices=["cartesian", "hybrid", "parallel"],
                        help="seed 000's task-space laws instead: cartesian (puma560 MOVE LINEAR"
                             " against computed torque) or hybrid (the seed's 2R on a circle, a "
                             "puma560 grinding pass) or parallel (the five-bar)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def execute(args: argparse.Namespace) -> int:
    from vrc.controller.model import load_robot
    from vrc.controller.servo import JOINT_LAWS, ControlLaw, ServoError
    from vrc.controller.sim import ServoSim, reference_scenario

    if args.law is not None:
        return _task_law(args)
    if not 0.0 < args.fraction <= 1.0:
        raise UsageError(f"--fraction must be in (0, 1], got {args.fraction}")
    if not -0.9 < args.mass_error < 10.0:
        raise UsageError(f"--mass-error must be in (-0.9, 10), got {args.mass_error}")
    robot = load_robot(args.robot)
    laws = [ControlLaw(c) for c in args.control] if args.control else list(JOINT_LAWS)
    reference = reference_scenario(robot, args.fraction)
    cases = [(law.value, law, None) for law in laws]
    if args.mass_error and ControlLaw.COMPUTED_TORQUE in laws:
        cases.append((f"computed-torque, model mass x{1 + args.mass_error:g}",
                      ControlLaw.COMPUTED_TORQUE, robot.perturbed(1.0 + args.mass_error)))
    rows = []
    worst = 0
    for label, law, model in cases:
        sim = ServoSim(robot, law, model=model)
        try:
            run = sim.run(reference)
        except ServoError as exc:
            raise UsageError(f"{label}: {exc}") from None
        finally:
            sim.close()
        st = run.stats
        rows.append({
            "law": label,
            "bus": f"{run.profile.cycle_s * 1e3:g} ms {'CAN FD' if run.profile.fd else 'CAN'}",
            "rms_rad": st.rms.tolist(),
            "max_rad": st.max.tolist(),
            "rms_all_rad": st.rms_all,
            "max_all_rad": st.max_all,
            "faults": [f.describe() for f in run.faults],
            "realtime_factor": run.realtime_factor,
        })
        worst = max(worst, 3 if run.faults else 0)
    if args.json:
        print(json.dumps({"robot": robot.name, "fraction": args.fraction,
                          "duration_s": reference.duration, "rows": rows}, indent=2))
    else:
        print(_table(robot, args.fraction, reference.duration, rows))
    return worst


def _table(robot: object, fraction: float, duration: float, rows: list[dict]) -> str:
    n = robot.dof
    head = f"{'law':<38} {'bus':<12}" + "".join(f"{'J' + str(i + 1):>8}" for i in range(n))
    lines = [
        f"{robot.name}: every axis out and back at {fraction:.0%} of its velocity and "
        f"acceleration limits ({duration:.2f} s + 0.2 s settling); joint error q_d - q in mrad",
        head + f"{'all':>9}",
    ]
    for row in rows:
        for kind in ("rms", "max"):
            values = "".join(f"{1e3 * v:8.3f}" for v in row[f"{kind}_rad"])
            lines.append(f"{row['law'] + ' ' + kind:<38} {row['bus']:<12}{values}"
                         f"{1e3 * row[f'{kind}_all_rad']:9.3f}")
        for fault in row["faults"]:
            lines.append(f"    fault: {fault}")
    return "\n".join(lines)


def _task_law(args: argparse.Namespace) -> int:
    """`vrc servo --law cartesian|hybrid`: the seed-000 scenarios of controller.task_scenarios."""
    from vrc.controller import task_scenarios as ts
    from vrc.controller.model import load_robot

    if not -0.9 < args.mass_error < 10.0:
        raise UsageError(f"--mass-error must be in (-0.9, 10), got {args.mass_error}")
    puma = load_robot("puma560")
    if args.law == "cartesian":
        rows = ts.cartesian_rows(puma, args.mass_error)
        head = (f"puma560: MOVE LINEAR of 365 mm at 0.6 m/s, 1 ms CAN FD; Cartesian error "
                f"|p_d - p| and |log(R_d R^T)|\n{'law':<34}{'max mm':>9}{'rms mm':>9}"
                f"{'max mrad':>10}{'rms mrad':>10}{'damped':>8}")
        lines = [f"{r['law']:<34}{r['max_mm']:9.4f}{r['rms_mm']:9.4f}{r['max_mrad']:10.4f}"
                 f"{r['rms_mrad']:10.4f}{r['damped_cycles']:8d}" for r in rows]
    elif args.law == "parallel":
        rows = ts.parallel_rows(load_robot("fivebar"), args.mass_error)
        head = (f"fivebar: both actuated joints out and back by 0.25 rad (0.4 s strokes), 1 ms "
                f"CAN FD; joint error in mrad, passive joints estimated by direct kinematics vs "
                f"the plant's\n{'law':<30}{'J1 rms':>8}{'J2 rms':>8}{'J1 max':>8}{'J2 max':>8}"
                f"{'est mrad':>10}{'drift um':>10}")
        lines = [f"{r['law']:<30}{r['rms_mrad'][0]:8.4f}{r['rms_mrad'][1]:8.4f}"
                 f"{r['max_mrad'][0]:8.4f}{r['max_mrad'][1]:8.4f}"
                 f"{r['passive_est_err_mrad']:10.4f}{r['drift_um']:10.3f}" for r in rows]
    else:
        rows = ts.hybrid_rows(load_robot("planar2r"), puma, args.mass_error)
        head = (f"hybrid: normal force error f_n - lambda, constraint error (penetration), "
                f"path error along the surface, work of the normal part\n{'case':<34}"
                f"{'f max N':>9}{'f rms N':>9}{'d max mm':>10}{'path mm':>9}{'W_n J':>9}")
        lines = [f"{r['case']:<34}{r['force_max_n']:9.3f}{r['force_rms_n']:9.3f}"
                 f"{r['constraint_max_mm']:10.4f}{r['path_max_mm']:9.4f}"
                 f"{r['normal_work_j']:9.4f}" for r in rows]
    faults = [f for r in rows for f in r["faults"]]
    if args.json:
        print(json.dumps({"law": args.law, "rows": rows}, indent=2, default=float))
    else:
        print("\n".join([head, *lines, *(f"    fault: {f}" for f in faults)]))
    return 3 if faults else 0
