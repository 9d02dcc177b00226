"""`vrc replay --video` of a pack run: the frames show the arm at the trace's joint values.

Oracles: a fresh render of the same pose (the frame must match it, and not a render of another
pose), and the robot's forward kinematics projected through the figure's camera onto the frame
(the pixel at the middle of the upper arm is the arm's colour)."""

from __future__ import annotations

import itertools
import shutil
import subprocess

import numpy as np
import pytest
from vrc.controller.model import load_robot
from vrc.controller.trace import read_trace
from vrc.controller.view.video import ArmRenderer, frame_times, row_at, trace_joints

from tests.integration.conftest import PROGRAMS, run_vrc

FPS = 10.0
SIZE = (320, 240)


@pytest.fixture(scope="module")
def pack_trace(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pack")
    trace = folder / "pack.csv"
    done = run_vrc("run", str(PROGRAMS / "pack.pdl"), "--until", "1.6", "--trace", str(trace))
    assert done.returncode == 0, done.stderr
    return trace


def _reference(robot, trace, row):
    """A render of trace row ``row`` made here, with the same path and trace drawn."""
    q, qd = trace_joints(trace, "q"), trace_joints(trace, "qd")
    t = trace["t"]
    renderer = ArmRenderer(robot, SIZE, np.array([robot.fk(x)[:3, 3] for x in qd]))
    tcp = np.column_stack([trace["x"], trace["y"], trace["z"]])
    title = f"pack  t {t[row]:6.2f} s  line {int(trace['line'][row])}"
    return renderer, renderer.render(q[row], title, tcp[: row + 1])


def _upper_arm_pixel(renderer, robot, q):
    """Pixel (row, col) of the middle of link 2's centre line, projected with the figure's
    camera from the robot's own forward kinematics."""
    from mpl_toolkits.mplot3d import proj3d

    frames = renderer.kin.link_frames(q)
    j = robot.spec.joints[1]
    mid = frames[2] @ np.array([0.5 * j.a, 0.0, 0.5 * j.d, 1.0])
    ax = renderer.ax
    x2, y2, _ = proj3d.proj_transform(mid[0], mid[1], mid[2], ax.get_proj())
    px, py = ax.transData.transform((x2, y2))
    return round(SIZE[1] - py), round(px)


def _is_arm_colour(rgb) -> bool:
    r, g, b = (int(v) for v in rgb)
    return r > 170 and 70 < g < 170 and b < 90


def test_gif_frames_show_the_trace_poses(pack_trace, tmp_path):
    from PIL import Image

    out = tmp_path / "pack.gif"
    done = run_vrc("replay", str(pack_trace), "--video", str(out), "--fps", f"{FPS:g}",
                   "--size", f"{SIZE[0]}x{SIZE[1]}")
    assert done.returncode == 0, done.stderr
    robot = load_robot("puma560")
    trace = read_trace(pack_trace)
    t = trace["t"]
    times = frame_times(float(t[-1] - t[0]), FPS) + t[0]
    gif = Image.open(out)
    assert gif.n_frames == len(times)
    q = trace_joints(trace, "q")
    # the frame pair with the largest joint motion between them
    rows = [row_at(t, ts) for ts in times]
    k_a, k_b = 0, int(np.argmax([np.abs(q[r] - q[rows[0]]).max() for r in rows]))
    assert np.degrees(np.abs(q[rows[k_b]] - q[rows[k_a]]).max()) > 5.0, "the arm must move"
    for k, other in ((k_a, k_b), (k_b, k_a)):
        gif.seek(k)
        frame = np.asarray(gif.convert("RGB"), dtype=float)
        renderer, same = _reference(robot, trace, rows[k])
        _, different = _reference(robot, trace, rows[other])
        err_same = np.abs(frame - same).mean()
        err_other = np.abs(frame - different).mean()
        assert err_same < 2.0, err_same  # palette quantisation only
        assert err_other > 3 * err_same + 0.5, (err_same, err_other)
        r, c = _upper_arm_pixel(renderer, robot, q[rows[k]])
        assert _is_arm_colour(frame[r, c]), frame[r, c]
        r2, c2 = _upper_arm_pixel(renderer, robot, q[rows[other]])
        if np.hypot(r2 - r, c2 - c) > 25:  # elsewhere in the other pose: background there
            assert not _is_arm_colour(frame[r2, c2]), frame[r2, c2]


def test_renderer_centre_lines_end_at_fk():
    robot = load_robot("puma560")
    renderer = ArmRenderer(robot, SIZE)
    rng = np.random.default_rng(5)
    for q in rng.uniform(robot.q_min, robot.q_max, size=(50, robot.dof)):
        segs = renderer.segments(q)
        np.testing.assert_allclose(segs[-1][1], robot.fk(q)[:3, 3], atol=1e-12)
        for (_a, b), (c, _d) in itertools.pairwise(segs):
            np.testing.assert_allclose(b, c, atol=1e-12)  # one connected chain


@pytest.mark.skipif(shutil.which("ffmpeg") is None or shutil.which("ffprobe") is None,
                    reason="Debian's ffmpeg is not installed (apt-get install ffmpeg)")
def test_mp4_has_every_frame(pack_trace, tmp_path):
    out = tmp_path / "pack.mp4"
    done = run_vrc("replay", str(pack_trace), "--video", str(out), "--fps", "5", "--size",
                   "160x120")
    assert done.returncode == 0, done.stderr
    probe = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                            "-show_entries", "stream=nb_read_frames,width,height,codec_name",
                            "-of", "csv=p=0", str(out)], capture_output=True, text=True,
                           timeout=60)
    codec, width, height, frames = probe.stdout.strip().split(",")
    t = read_trace(pack_trace)["t"]
    assert (codec, width, height) == ("h264", "160", "120")
    assert int(frames) == len(frame_times(float(t[-1] - t[0]), 5.0))


def _main(capsys, *argv: str) -> tuple[int, str]:
    from vrc.controller.cli import main

    code = main(list(argv))
    return code, capsys.readouterr().err


def test_replay_rejects_bad_input(pack_trace, tmp_path, capsys):
    code, err = _main(capsys, "replay", str(pack_trace), "--video", str(tmp_path / "x.avi"))
    assert code == 2 and "use a .gif or .mp4" in err
    code, err = _main(capsys, "replay", str(pack_trace), "--robot", "planar2r", "--video",
                      str(tmp_path / "x.gif"))
    assert code == 2 and "a trace of a 6-joint arm" in err
    code, err = _main(capsys, "replay", str(tmp_path / "none.csv"), "--video",
                      str(tmp_path / "x.gif"))
    assert code == 2 and "trace file not found" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0.0,1.0\n")
    code, err = _main(capsys, "replay", str(bad), "--video", str(tmp_path / "x.gif"))
    assert code == 2 and "no column" in err
    code, err = _main(capsys, "replay", str(pack_trace))
    assert code == 2 and "--view" in err
    assert "Traceback" not in err
