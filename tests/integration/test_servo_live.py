"""Live: the servo stack on a threaded python-can bus, paced by the wall clock at a 10 ms cycle
for 2 s (the only servo test that takes wall time). Timing is reported, not asserted: these
machines are shared and noisy. The same test runs on SocketCAN vcan0 where the kernel has it."""

from __future__ import annotations

import os
import socket

import pytest
from vrc.controller.master import MasterState
from vrc.controller.model import load_robot
from vrc.controller.sim import reference_scenario, run_live


def _socketcan_skip_reason() -> str | None:
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no socket.AF_CAN"
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError as exc:
        return f"the kernel does not support AF_CAN sockets ({exc.strerror}, errno {exc.errno})"
    if not os.path.exists("/sys/class/net/vcan0"):
        return "no vcan0 interface (ip link add dev vcan0 type vcan && ip link set up vcan0)"
    return None


@pytest.mark.slow
@pytest.mark.parametrize(
    ("interface", "channel"),
    [
        ("virtual", "vrc-live-test"),
        pytest.param("socketcan", "vcan0", marks=pytest.mark.vcan),
    ],
)
def test_live_motion_completes_without_fault_and_reports_timing(
    interface, channel, record_property
):
    if interface == "socketcan" and (reason := _socketcan_skip_reason()):
        pytest.skip(f"socketcan vcan0 unavailable: {reason}")
    robot = load_robot("puma560")
    reference = reference_scenario(robot, 0.7)
    report = run_live(robot, reference, interface=interface, channel=channel,
                      cycle_s=0.010, total_s=2.0)
    print("\n" + report.describe())
    record_property("live_report", report.describe())
    assert report.faults == ()
    assert report.final_state is MasterState.RUNNING
    assert report.motion_s >= reference.duration  # the whole motion ran
    # Tracking is not a timing claim: the drives' loops run in simulated time per SYNC.
    assert report.stats.max_all < 0.1
