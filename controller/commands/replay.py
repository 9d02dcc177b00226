"""`vrc replay TRACE.csv --view [PORT] | --video OUT.gif|OUT.mp4`: play a recorded run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vrc.controller.commands.run import DEFAULT_VIEW_PORT, port_number
from vrc.controller.errors import UsageError

HELP = "replay a trace (vrc run --trace) in the 3-D view, or render it to a video file"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trace", type=Path, metavar="TRACE.csv")
    parser.add_argument("--robot", default="puma560",
                        help="the robot the trace was recorded with (default puma560)")
    parser.add_argument("--view", nargs="?", const=DEFAULT_VIEW_PORT, type=port_number,
                        metavar="PORT", help="serve the replay on http://127.0.0.1:PORT/ until "
                        f"Ctrl-C (default {DEFAULT_VIEW_PORT}; 0 = any free port)")
    parser.add_argument("--video", type=Path, metavar="OUT.gif|OUT.mp4",
                        help="render the trace offscreen to a video file")
    parser.add_argument("--fps", type=_fps, default=15.0, help="video frame rate (default 15)")
    parser.add_argument("--size", type=_size, default=(640, 480), metavar="WxH",
                        help="video size in pixels (default 640x480)")


def _fps(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 < value <= 60:
        raise argparse.ArgumentTypeError(f"must be within (0, 60], got {text}")
    return value


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if not (64 <= w <= 3840 and 64 <= h <= 2160 and w % 2 == 0 and h % 2 == 0):
        raise argparse.ArgumentTypeError(f"need even sizes within 64x64..3840x2160, got {text}")
    return w, h


def load_trace(path: Path, robot) -> dict:
    """Read a trace and check it fits the robot; UsageError naming the problem otherwise."""
    from vrc.controller.trace import read_trace

    if not path.is_file():
        raise UsageError(f"{path}: trace file not found")
    try:
        trace = read_trace(path)
    except (ValueError, StopIteration, IndexError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: not a vrc trace ({exc or 'empty'})") from None
    missing = [c for c in ("t", "x", "y", "z", *(f"q{i}" for i in range(1, robot.dof + 1)),
                           *(f"qd{i}" for i in range(1, robot.dof + 1))) if c not in trace]
    if missing:
        raise UsageError(f"{path}: no column {missing[0]!r} (is it a trace of {robot.name}?)")
    n = sum(1 for k in trace if k.startswith("qd") and k[2:].isdigit())
    if n != robot.dof:
        raise UsageError(f"{path}: a trace of a {n}-joint arm, but --robot {robot.name} has "
                         f"{robot.dof} joints")
    if len(trace["t"]) == 0:
        raise UsageError(f"{path}: the trace has no rows")
    return trace


def execute(args: argparse.Namespace) -> int:
    from vrc.controller.model import load_robot

    if args.view is None and args.video is None:
        raise UsageError("replay: give --view [PORT] and/or --video OUT.gif|OUT.mp4")
    robot = load_robot(args.robot)
    trace = load_trace(args.trace, robot)
    if args.video is not None:
        from vrc.controller.view.video import write_video

        count = write_video(robot, trace, args.video, args.fps, args.size, args.trace.stem)
        print(f"wrote {args.video}: {count} frames at {args.fps:g} fps", flush=True)
    if args.view is not None:
        from vrc.controller.view.replay import ReplayView

        view = ReplayView(robot, trace, args.view, f"vrc replay {args.trace.name}")
        print(f"view: {view.url} (Ctrl-C to quit)", file=sys.stderr, flush=True)
        try:
            view.run()
        except KeyboardInterrupt:
            pass
        finally:
            view.close()
    return 0
