"""The control unit on the whole stack (interpreter → planner → servo → CANopen → drives →
plant), lock-step: HOLD/START and override keep the path, faults and errors end the run with
the right exit code and message, runs are deterministic."""

from __future__ import annotations

import numpy as np
import pytest
from vrc.controller.trace import read_trace
from vrc.controller.unit import ControlUnit, Injection, RunOptions, UnitState

from tests.integration.conftest import run_vrc

A = np.array([0.55, -0.15, 0.40])
B = np.array([0.55, 0.15, 0.40])


def _distance_from_segment(p: np.ndarray) -> float:
    d = B - A
    s = np.clip((p - A) @ d / (d @ d), 0.0, 1.0)
    return float(np.linalg.norm(p - (A + s * d)))


def _unit(program, **kw) -> ControlUnit:
    unit = ControlUnit(RunOptions(program=program, **kw), write=lambda text: None)
    unit.load(program)
    unit.drives_on()
    unit.start_program()
    return unit


def _run_to_linear(unit: ControlUnit) -> float:
    while len(unit.arm.requests) < 2:
        unit.step_cycle()
    return unit.time


def test_hold_in_a_linear_move_stops_on_the_line_and_start_resumes(line_program):
    unit = _unit(line_program)
    try:
        t0 = _run_to_linear(unit)
        while unit.time < t0 + 0.7:
            unit.step_cycle()
        unit.hold()
        assert unit.state is UnitState.HELD
        worst, positions = 0.0, []
        while unit.time < t0 + 2.5:
            unit.step_cycle()
            tcp = unit.robot.fk(unit.q)[:3, 3]
            worst = max(worst, _distance_from_segment(tcp))
            positions.append(tcp[1])
        # stopped on the line (within the 1 mm FINE tolerance), well short of the target
        assert worst < 1e-3
        assert np.ptp(positions[-50:]) < 1e-6  # at rest
        assert positions[-1] < B[1] - 0.05
        unit.resume()
        while unit.state is not UnitState.ENDED and unit.time < t0 + 10:
            unit.step_cycle()
            worst = max(worst, _distance_from_segment(unit.robot.fk(unit.q)[:3, 3]))
        assert unit.state is UnitState.ENDED
        assert np.linalg.norm(unit.robot.fk(unit.q)[:3, 3] - B) < 1e-3
        assert worst < 1e-3
    finally:
        unit.close()


def test_override_change_mid_move_keeps_the_path_and_slows_down(line_program):
    durations = {}
    for ovr_change in (None, 30.0):
        unit = _unit(line_program)
        try:
            t0 = _run_to_linear(unit)
            worst = 0.0
            while unit.state is not UnitState.ENDED and unit.time < t0 + 20:
                if ovr_change is not None and abs(unit.time - (t0 + 0.5)) < 1e-9:
                    unit.set_override(ovr_change)
                unit.step_cycle()
                worst = max(worst, _distance_from_segment(unit.robot.fk(unit.q)[:3, 3]))
            assert unit.state is UnitState.ENDED
            assert worst < 1e-3
            durations[ovr_change] = unit.time - t0
        finally:
            unit.close()
    # at 30 % the remaining ~1 s of motion takes about 1/0.3 as long
    assert durations[30.0] > durations[None] + 1.5


def test_two_lock_step_runs_give_identical_traces(line_program, tmp_path):
    traces = []
    for k in range(2):
        path = tmp_path / f"t{k}.csv"
        proc = run_vrc("run", str(line_program), "--until", "2.5", "--trace", str(path))
        assert proc.returncode == 0, proc.stderr
        traces.append(path.read_bytes())
    assert traces[0] == traces[1]
    assert len(traces[0]) > 10_000


def test_unreachable_position_exits_1_with_file_line_col(tmp_path):
    prog = tmp_path / "far.pdl"
    prog.write_text("PROGRAM far\nVAR p : POSITION\nBEGIN\n"
                    "  p := POS(3000, 0, 400, 0, 180, 0, '')\n  MOVE TO p\nEND far\n")
    proc = run_vrc("run", str(prog))
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert f"{prog}:5:3: error:" in proc.stderr
    assert "out of reach" in proc.stderr
    assert "MOVE TO p" in proc.stderr and "^" in proc.stderr


def test_drive_fault_exits_3_names_the_drive_and_the_trace_is_complete(line_program, tmp_path):
    trace = tmp_path / "fault.csv"
    proc = run_vrc("run", str(line_program), "--inject", "drive:3@1.5", "--trace", str(trace))
    assert proc.returncode == 3
    assert "Traceback" not in proc.stderr
    assert "drive 3" in proc.stderr and "0x4310" in proc.stderr
    data = read_trace(trace)
    assert data["t"][-1] >= 1.5
    # one row per 4 ms bus cycle, none missing, up to (and past) the fault
    assert np.allclose(np.diff(data["t"]), 0.004)


@pytest.mark.parametrize("argv, fragment", [
    (["run", "nosuch.pdl"], "no such PDL2 program"),
    (["run", "{prog}", "--control", "magic"], "invalid choice"),
    (["run", "{prog}", "--inject", "drive3"], "expected drive|heartbeat|tpdo|node"),
    (["run", "{prog}", "--override", "150"], "--override: must be within 1..100"),
    (["run", "{prog}", "--cycles", "0"], "must be at least 1"),
    (["run", "{prog}", "--io", "missing.toml"], "missing.toml: file not found"),
    (["run", "{prog}", "--robot", "nosuch"], "unknown robot 'nosuch'"),
    (["run", "{prog}", "--can-log", "x.txt"], "use a .log, .asc or .blf file"),
])
def test_usage_errors_exit_2_without_traceback(line_program, argv, fragment):
    argv = [a.replace("{prog}", str(line_program)) for a in argv]
    proc = run_vrc(*argv)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert fragment in proc.stderr


def test_trace_and_plot_files(line_program, tmp_path):
    trace, plot = tmp_path / "run.csv", tmp_path / "run.png"
    proc = run_vrc("run", str(line_program), "--trace", str(trace), "--plot", str(plot))
    assert proc.returncode == 0, proc.stderr
    data = read_trace(trace)
    for col in ("t", "qd1", "q6", "v3", "tau2", "e5", "x", "y", "z", "a", "e_", "r", "line"):
        assert col in data
    # the commanded (qd) and measured (q) columns differ by the following error columns
    np.testing.assert_allclose(data["qd1"] - data["q1"], data["e1"], atol=1e-8)
    # the last rows are at the end of the line
    assert abs(data["y"][-1] - B[1]) < 1e-3
    png = plot.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_can_log_reads_back_frame_for_frame(line_program, tmp_path, suffix):
    import can

    path = tmp_path / f"bus{suffix}"
    unit = ControlUnit(RunOptions(program=line_program, until=1.0, can_log=path),
                       write=lambda text: None)
    seen: list[can.Message] = []
    unit.servo.listeners.append(seen.append)  # an independent tap on the same bus
    unit.load(line_program)
    summary = unit.run()
    assert summary.exit_code == 0
    logged = list(can.LogReader(str(path)))
    assert len(logged) == len(seen) > 1000
    # .asc stores times relative to its first frame: compare times from the first frame on
    t0_log, t0_seen = logged[0].timestamp, seen[0].timestamp
    for a, b in zip(logged, seen, strict=True):
        assert a.arbitration_id == b.arbitration_id
        assert bytes(a.data) == bytes(b.data)
        assert a.is_fd == b.is_fd
        assert abs((a.timestamp - t0_log) - (b.timestamp - t0_seen)) < 1e-5


@pytest.mark.realtime
def test_run_on_the_live_virtual_bus_reports_its_timing(line_program, tmp_path):
    """The same program on python-can's threaded `virtual` bus, paced by the wall clock at a
    10 ms SYNC: it completes; jitter and missed cycles are reported, not asserted."""
    log = tmp_path / "live.log"
    proc = run_vrc("run", str(line_program), "--bus", "virtual:vrc-test", "--json",
                   "--can-log", str(log))
    assert proc.returncode == 0, proc.stderr
    import json

    summary = json.loads(proc.stdout)
    assert summary["status"] == "ENDED"
    assert "jitter p50" in summary["message"] and "missed cycles" in summary["message"]
    assert "at b" in proc.stderr
    assert len(log.read_text().splitlines()) > 200


def test_socketcan_without_the_kernel_support_is_a_clear_error(line_program):
    proc = run_vrc("run", str(line_program), "--bus", "socketcan:vcan-nonexistent")
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "cannot open socketcan bus 'vcan-nonexistent'" in proc.stderr


def test_emergency_stop_exits_3_and_stops_every_axis(line_program, tmp_path):
    trace = tmp_path / "estop.csv"
    proc = run_vrc("run", str(line_program), "--inject", "estop:0@1.2", "--trace", str(trace))
    assert proc.returncode == 3
    assert "emergency stop (--inject) at 1.200 s" in proc.stderr
    data = read_trace(trace)
    assert 1.2 <= data["t"][-1] < 1.3  # the quick stop takes a few cycles, then the run ends
    # the plant itself (the true arm behind the drives) is at rest at the end
    unit = ControlUnit(RunOptions(program=line_program, inject=(Injection.parse("estop:0@1.2"),)),
                       write=lambda text: None)
    unit.load(line_program)
    summary = unit.run()
    assert summary.exit_code == 3 and "emergency stop" in summary.message
    assert np.abs(unit.servo.system.qd).max() < 1e-9


def test_bad_variable_file_exits_2_naming_file_variable_and_value(tmp_path):
    prog = tmp_path / "p.pdl"
    prog.write_text("PROGRAM p\nVAR home : POSITION\nBEGIN\n  MOVE TO home\nEND p\n")
    (tmp_path / "p.var").write_text('[home]\ntype = "POSITION"\n'
                                    'value = { x = "far", y = 0, z = 0, a = 0, e = 0, r = 0 }\n')
    proc = run_vrc("run", str(prog))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "p.var: variable home: field 'value.x'" in proc.stderr and '"far"' in proc.stderr
