"""`vrc bench view`: does the 3-D view slow the lock-step run?

``programs/pack.pdl`` (with its .var and .io.toml) runs in lock-step, as fast as it can, built
and run exactly as `vrc run PROGRAM --cycles N [--view 0]` builds and runs it
(:func:`controller.commands.run._build`; the view's publisher as the run's progress callback,
as :func:`controller.commands.run._run` passes it): whatever `vrc run --view` changes in the
unit, the bench measures too.

**Paired runs** (:data:`CYCLES` cycles each), three ways per repeat: without a view; with the
view served whose only tab was opened and closed again before the run (a closed tab); and with
the view open and rendering in headless Chromium (Playwright driving the system browser,
software WebGL, when both are installed). The order rotates from repeat to repeat and each
repeat's ratios are taken against that repeat's own run without a view. Before each run with a
browser the bench waits until the browser is quiet (:func:`_browser_quiet`): a page just loaded
goes on compiling shaders and drawing for 2 to 20 s, which is not the cost of a connected view.

**The alternating run** (about :data:`ALT_WALL_S` of wall time) keeps the page open and switches
the view's updates on and off every :data:`SEGMENT_S` of wall time (:meth:`LiveView.hold`;
held, the page stands still and draws nothing, and the unit runs as without a view), and
compares each updated segment with its two held neighbours. On a shared machine whose load
drifts by tens of per cent within a minute, whole runs seconds apart differ by more than any
view could cost (real-time factors of the same run from 10 to 22 were seen here at a load of
6); this within-run comparison is the figure to trust for the issue's target.

Real-time factor (RTF) = simulated s / wall s of ``ControlUnit.run``. On a shared machine the
wall clock mostly measures what share of the cores the scheduler gave the run (other users, and
the browser's software rasterizer, which competes like any other program), so the control
loop's own thread CPU per simulated second is compared too (the loop's thread clock): it grows
only if the view makes the simulation do more work (interpreter lock, smaller blocks of cycles,
caches). Also reported: the CPU of every thread of this process by name
(``/proc/self/task/*/stat``), of the view process, and of the browser by process kind
(renderer: the page's scripts and layout; GPU process: the software rasterizer), the page's
animation frames per second, and the browser alone without a run (the page open for
:data:`RENDER_S` with the arm still, then moving). The load average is logged with every run.
``VRC_BENCH_VIEW_REPEATS`` sets the number of repeats (default 5; ``--quick``: 1),
``VRC_BENCH_VIEW_CYCLES`` the pack cycles per paired run (default :data:`CYCLES`),
``VRC_BENCH_VIEW_FPS`` the view's frame rate (default: the view's own default; a given rate is
used by a software renderer too). Each run is logged on stderr.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from vrc.controller.bench.report import BenchReport, BenchRow, Better

#: pack cycles per paired run (3.3 s simulated each; ``VRC_BENCH_VIEW_CYCLES``): at 4 a run
#: lasted 0.3 s of wall, and the same run's loop CPU varied by 30 % from run to run here
CYCLES = 12
MODES = ("none", "closed", "browser")
ALT_WALL_S = 50.0  # s of wall time the alternating run aims at (about twelve updated segments)
PACK_CYCLE_S = 3.3  # s simulated per pack cycle
ALT_MIN_CYCLES, ALT_MAX_CYCLES = 20, 400
SEGMENT_S = 2.0  # s of wall time per segment of the alternating run
SEGMENT_SKIP_S = 0.5  # s at the start of a segment left out (the browser settles 0.25 s)
SETTLE_S = 2.0  # s of wall time between opening the page (or the last run) and the run
RENDER_S = 8.0  # s of wall time per renderer-alone measurement
QUIET_CORES = 0.2  # browser CPU [cores] under which a page open with the arm still has settled
_CHROMIUM_ARGS = ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]
_LOAD_TIMEOUT_MS = 120_000


def _programs() -> Path:
    from vrc.controller.bench.process import _programs as shipped

    return shipped()


def _proc_cpu(pid: int) -> float:
    """CPU seconds (user + system) of process ``pid`` so far (Linux; 0 when unknown)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return 0.0


def _build(program: Path, cycles: int, view: bool):
    """(unit, live view or None) exactly as ``vrc run PROGRAM --cycles N [--view 0]`` builds
    them (:func:`controller.commands.run._build`, with ``--view-fps`` from
    ``VRC_BENCH_VIEW_FPS`` when set); the program's output and the view's URL line go nowhere."""
    import argparse

    from vrc.controller.commands import run as run_command

    parser = argparse.ArgumentParser()
    run_command.configure(parser)
    argv = [str(program), "--cycles", str(cycles)]
    if view:
        argv += ["--view", "0"]
        if _fps() is not None:
            argv += ["--view-fps", str(_fps())]
    args = parser.parse_args(argv)
    saved = sys.stdout, sys.stderr
    sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (the unit keeps writing)
    try:
        unit, live, _program, _trace, _scratch = run_command._build(args)
    finally:
        sys.stdout, sys.stderr = saved
    return unit, live


def _run_unit(unit, view):
    """``unit.run`` as `vrc run` calls it (:func:`controller.commands.run._run`): with the
    view's publisher as the progress callback when there is a view. Returns (summary,
    publisher or None)."""
    if view is not None and hasattr(view, "publisher"):
        publisher = view.publisher(None, unit)
        return unit.run(publisher), publisher
    return unit.run(), None


def _threads(pid: int) -> dict[str, float]:
    """CPU seconds so far of each thread of ``pid`` by name (``/proc/PID/task/*/stat``; threads
    of one name summed)."""
    out: dict[str, float] = {}
    tick = os.sysconf("SC_CLK_TCK")
    with contextlib.suppress(OSError):
        for task in Path(f"/proc/{pid}/task").iterdir():
            try:
                text = (task / "stat").read_text()
            except OSError:
                continue
            name = text[text.index("(") + 1:text.rindex(")")]
            fields = text.rsplit(")", 1)[1].split()
            out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return out


def _page_frames(page) -> float:
    """Animation frames the page has drawn so far (controller.view.pacing counts them)."""
    if page is None:
        return 0.0
    try:
        return float(page.evaluate("window.__vrcPacing ? window.__vrcPacing.frames : 0"))
    except Exception:  # the page is gone
        return 0.0


def _browser_kinds(pids: list[int]) -> dict[str, float]:
    """CPU seconds so far of the browser's processes by kind: renderer (the page's scripts,
    layout, painting), gpu (the software rasterizer: WebGL and compositing), other."""
    out = {"renderer": 0.0, "gpu": 0.0, "other": 0.0}
    for pid in pids:
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        kind = ("renderer" if b"--type=renderer" in cmd else
                "gpu" if b"--type=gpu-process" in cmd else "other")
        out[kind] += _proc_cpu(pid)
    return out


def _browser_pids() -> list[int]:
    """The Chromium processes started by this process (through Playwright's driver)."""
    parents: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            parents.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [os.getpid()]
    while todo:
        for child in parents.get(todo.pop(), []):
            todo.append(child)
            with contextlib.suppress(OSError):
                if "chrom" in Path(f"/proc/{child}/comm").read_text():
                    found.append(child)
    return found


def _browser_cpu(pids: list[int]) -> float:
    return sum(_proc_cpu(pid) for pid in pids)


def _browser_quiet(timeout_s: float = 30.0) -> float:
    """Wait (≤ ``timeout_s``) until the browser's processes use under :data:`QUIET_CORES` over
    a second: a page just loaded goes on compiling shaders and drawing its first frames (on
    this machine for 2 to 20 s, at up to 1.5 cores), a closed one goes on costing for seconds;
    neither belongs to the run. Returns the wait [s]."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout_s:
        pids = _browser_pids()
        c0 = _browser_cpu(pids)
        time.sleep(1.0)
        if _browser_cpu(pids) - c0 < QUIET_CORES:
            break
    return time.perf_counter() - t0


def _env_value(name: str, parse, default, what: str):
    """``parse`` of environment variable ``name`` (``default`` when unset or empty); a value
    it refuses is said by name (``what`` it should be), not raised as a traceback."""
    value = os.environ.get(name, "").strip()
    if not value:
        return default
    try:
        return parse(value)
    except ValueError:
        raise SystemExit(f"vrc bench view: {name}={value!r}: not {what}") from None


def _count(text: str) -> int:
    """A count from its text (at least 1)."""
    return max(1, int(text))


def _cycles() -> int:
    """Pack cycles per paired run: ``VRC_BENCH_VIEW_CYCLES`` or :data:`CYCLES`."""
    return _env_value("VRC_BENCH_VIEW_CYCLES", _count, CYCLES, "an integer")


def _fps() -> float | None:
    """The view's frame rate: ``VRC_BENCH_VIEW_FPS`` (None: the view's own default)."""
    return _env_value("VRC_BENCH_VIEW_FPS", float, None, "a number")


def _run_once(program: Path, mode: str, browser) -> dict:
    """One run of ``program``; mode none|closed|browser. Returns rtf, load (before, after),
    cpu (control loop thread CPU per simulated s), feed (CPU of this process's other threads /
    control loop's, %), view (view process CPU / control loop's, %), browser [cores] and its
    split by process kind, frames published, wall [s]."""
    unit, view = _build(program, _cycles(), mode != "none")
    page = None
    if view is not None and browser is not None:  # without one, "closed" = never opened
        page = browser.new_page(viewport={"width": 1000, "height": 760})
        page.goto(view.url, timeout=_LOAD_TIMEOUT_MS)
        page.wait_for_selector("text=q [deg]", timeout=_LOAD_TIMEOUT_MS)
        if mode == "closed":
            page.close()
            page = None
            for _ in range(200):  # until the view process has seen the tab go (≤ 10 s)
                if view.clients == 0:
                    break
                time.sleep(0.05)
    time.sleep(SETTLE_S)  # the browser's work on the page load (or the last close) dies down
    quiet = _browser_quiet() if browser is not None else 0.0
    try:
        load = os.getloadavg()[0]
        frames0 = view.frames if view is not None else 0
        view_cpu0 = _proc_cpu(view._proc.pid) if view is not None else 0.0
        pids = _browser_pids() if browser is not None else []
        kinds0 = _browser_kinds(pids)
        threads0 = _threads(os.getpid())
        drawn0 = _page_frames(page)
        t0, main0, proc0 = time.perf_counter(), time.thread_time(), time.process_time()
        summary, publisher = _run_unit(unit, view)
        wall = time.perf_counter() - t0
        main = time.thread_time() - main0
        others = time.process_time() - proc0 - main
        threads1 = _threads(os.getpid())
        view_cpu = (_proc_cpu(view._proc.pid) - view_cpu0) if view is not None else 0.0
        frames = (view.frames - frames0) if view is not None else 0
        kinds = {k: (v - kinds0[k]) / wall for k, v in _browser_kinds(pids).items()}
        drawn = (_page_frames(page) - drawn0) / wall
    finally:
        if page is not None:
            page.close()
        if view is not None:
            view.close()
        unit.close()
    busy = {name: cpu - threads0.get(name, 0.0) for name, cpu in threads1.items()}
    return {"rtf": summary.simulated_s / wall, "frames": frames, "feed": 100 * others / main,
            "view": 100 * view_cpu / main, "load": load, "load_after": os.getloadavg()[0],
            "cpu": main / summary.simulated_s, "browser": sum(kinds.values()), "kinds": kinds,
            "quiet": quiet, "wall": wall, "page_fps": drawn,
            "publish": 0.0 if publisher is None else 100 * publisher.spent / main,
            "blocks": unit.max_block_cycles,
            "threads": {k: v for k, v in busy.items() if v > 0.005}}


def _alternating(program: Path, browser, rtf: float) -> list[tuple[float, float]]:
    """One long run with the page open in ``browser``, the view's updates switched on and off
    every :data:`SEGMENT_S` of wall time (:meth:`LiveView.hold`), about :data:`ALT_WALL_S` long
    at the real-time factor ``rtf`` of the runs without a view. Returns, per updated segment
    between two held ones, (real-time factor, control loop CPU per simulated s) each relative
    to the mean of its two neighbours' (measured over each segment after its first
    :data:`SEGMENT_SKIP_S`, while the browser's rendering follows the switch): drift in the
    machine's load at time scales above a few seconds cancels out."""
    import threading

    cycles = int(min(max(ALT_WALL_S * rtf / PACK_CYCLE_S, ALT_MIN_CYCLES), ALT_MAX_CYCLES))
    unit, view = _build(program, cycles, True)
    page = browser.new_page(viewport={"width": 1000, "height": 760})
    segments: list[tuple[bool, float, float]] = []  # (updated, real-time factor, cpu / sim s)
    done = threading.Event()
    loop_clock = time.pthread_getcpuclockid(threading.get_ident())  # unit.run runs here

    def switch() -> None:
        on = False
        while not done.is_set():
            view.hold(not on)
            if done.wait(SEGMENT_SKIP_S):
                return
            t0, s0, c0 = time.perf_counter(), unit.time, time.clock_gettime(loop_clock)
            if done.wait(SEGMENT_S - SEGMENT_SKIP_S):
                return
            sim = unit.time - s0
            if sim > 0:
                segments.append((on, sim / (time.perf_counter() - t0),
                                 (time.clock_gettime(loop_clock) - c0) / sim))
            on = not on

    try:
        page.goto(view.url, timeout=_LOAD_TIMEOUT_MS)
        page.wait_for_selector("text=q [deg]", timeout=_LOAD_TIMEOUT_MS)
        time.sleep(SETTLE_S)
        _browser_quiet()
        switcher = threading.Thread(target=switch, name="bench-switch", daemon=True)
        switcher.start()
        _run_unit(unit, view)
        done.set()
        switcher.join(timeout=5.0)
    finally:
        page.close()
        view.close()
        unit.close()
    out = []
    for k in range(1, len(segments) - 1):
        on, rtf_k, cpu_k = segments[k]
        if on and not segments[k - 1][0] and not segments[k + 1][0]:
            out.append((2 * rtf_k / (segments[k - 1][1] + segments[k + 1][1]),
                        2 * cpu_k / (segments[k - 1][2] + segments[k + 1][2])))
    return out


def _renderer_alone(browser) -> dict[str, float]:
    """Chromium's CPU [cores] with the page open and no run: the arm still, then moving."""
    from vrc.controller.model import load_robot
    from vrc.controller.view.live import ArmSnapshot, LiveView

    robot = load_robot("industrial6")
    home = np.array(robot.home, dtype=float)
    fps = _fps()
    view = LiveView(robot, 0, title="vrc bench view", **({} if fps is None else {"rate_hz": fps}))
    moving = {"on": False}
    t0 = time.perf_counter()

    def source() -> ArmSnapshot:
        t = time.perf_counter() - t0
        q = home + (0.6 * np.sin(0.8 * t) if moving["on"] else 0.0)
        return ArmSnapshot(t=t if moving["on"] else 0.0, q=q, q_ref=q, state="RUNNING",
                           program="bench", line=1)

    view.attach(source)
    page = browser.new_page(viewport={"width": 1000, "height": 760})
    out = {}
    try:
        page.goto(view.url, timeout=_LOAD_TIMEOUT_MS)
        page.wait_for_selector("text=q [deg]", timeout=_LOAD_TIMEOUT_MS)
        for case in ("still", "moving"):
            moving["on"] = case == "moving"
            time.sleep(SETTLE_S)
            if case == "still":
                _browser_quiet()
            pids = _browser_pids()
            c0, w0, f0 = _browser_kinds(pids), time.perf_counter(), _page_frames(page)
            time.sleep(RENDER_S)
            wall = time.perf_counter() - w0
            kinds = {k: (v - c0[k]) / wall for k, v in _browser_kinds(pids).items()}
            out[case] = sum(kinds.values())
            print(f"view bench: renderer alone, arm {case}: browser {out[case]:.2f} cores "
                  f"(renderer {kinds['renderer']:.2f}, gpu {kinds['gpu']:.2f}), page "
                  f"{(_page_frames(page) - f0) / wall:.1f} frames/s, load "
                  f"{os.getloadavg()[0]:.2f}", file=sys.stderr, flush=True)
    finally:
        page.close()
        view.close()
    return out


def _autogroup(pid: int) -> str:
    """The scheduling autogroup of ``pid`` ("" when unknown)."""
    try:
        return Path(f"/proc/{pid}/autogroup").read_text().split()[0]
    except (OSError, IndexError):
        return ""


def _browser():
    """(playwright, browser) driving Debian's chromium headless, or (None, None). Playwright
    starts it in a session of its own, as a user's browser is not in the session of the
    terminal that runs `vrc run` (with Linux's autogroup scheduling a session's threads share
    one share of the cores); the bench logs both autogroups."""
    chromium = shutil.which("chromium")
    if chromium is None:
        return None, None
    try:
        from playwright.sync_api import sync_playwright

        pw = sync_playwright().start()
    except Exception:  # no playwright
        return None, None
    try:
        return pw, pw.chromium.launch(executable_path=chromium, args=_CHROMIUM_ARGS)
    except Exception:  # it cannot drive this browser: measure without
        pw.stop()
        return None, None


def _log_run(k: int, repeats: int, mode: str, r: dict) -> None:
    kinds = r["kinds"]
    threads = " ".join(f"{name} {cpu:.2f}s" for name, cpu in sorted(r["threads"].items()))
    print(f"view bench: repeat {k + 1}/{repeats} {mode:7s} rtf {r['rtf']:.3f} "
          f"load {r['load']:.2f}->{r['load_after']:.2f} loop cpu/sim s {r['cpu']:.4f} "
          f"frames {r['frames']} publishing {r['publish']:.2f} % blocks {r['blocks']} "
          f"other threads {r['feed']:.2f} % "
          f"view process {r['view']:.1f} % browser {r['browser']:.2f} cores "
          f"page {r['page_fps']:.1f} frames/s "
          f"(renderer {kinds['renderer']:.2f}, gpu {kinds['gpu']:.2f}; quiet after "
          f"{r['quiet']:.0f} s) threads [{threads}]", file=sys.stderr, flush=True)


def run(quick: bool = False) -> BenchReport:
    """Measure; ``quick`` does one repeat."""
    repeats = 1 if quick else _env_value("VRC_BENCH_VIEW_REPEATS", _count, 5, "an integer")
    _cycles(), _fps()  # a bad value is said before the browser starts
    program = _programs() / "pack.pdl"
    pw, browser = _browser()
    modes = MODES if browser is not None else ("none", "closed")
    runs: list[dict[str, dict]] = []
    loads = [os.getloadavg()[0]]
    if browser is not None:
        groups = sorted({_autogroup(pid) for pid in _browser_pids()})
        print(f"view bench: this process in {_autogroup(os.getpid())}, the browser in "
              f"{' '.join(groups)}", file=sys.stderr, flush=True)
    try:
        # the first run of a process pays for compiling and warming caches: not counted
        warm = _run_once(program, "none", None)
        print(f"view bench: warm-up run (not counted) rtf {warm['rtf']:.3f}", file=sys.stderr,
              flush=True)
        for k in range(repeats):
            order = modes[k % len(modes):] + modes[:k % len(modes)]
            runs.append({})
            for mode in order:
                r = _run_once(program, mode, browser)
                runs[-1][mode] = r
                loads += [r["load"], r["load_after"]]
                _log_run(k, repeats, mode, r)
        rtf_none = float(np.median([r["none"]["rtf"] for r in runs]))
        alternating = [] if browser is None else _alternating(program, browser, rtf_none)
        loads.append(os.getloadavg()[0])
        if alternating:
            print("view bench: alternating segments, RTF / CPU per simulated s while updated, "
                  "relative to the neighbours: "
                  + " ".join(f"{x:.3f}/{c:.3f}" for x, c in alternating)
                  + f"; load {os.getloadavg()[0]:.2f}", file=sys.stderr, flush=True)
        alone = {} if browser is None else _renderer_alone(browser)
        loads.append(os.getloadavg()[0])
    finally:
        if browser is not None:
            browser.close()
        if pw is not None:
            pw.stop()

    def med(mode: str, key: str) -> float:
        return float(np.median([r[mode][key] for r in runs]))

    def ratios(mode: str, key: str) -> np.ndarray:  # paired with the same repeat's no-view run
        return np.array([r[mode][key] / r["none"][key] for r in runs])

    def kind(mode: str, name: str) -> float:
        return float(np.median([r[mode]["kinds"][name] for r in runs]))

    rows = [BenchRow("load average (1 min), lowest seen", float(min(loads)), ""),
            BenchRow("load average (1 min), highest seen", float(max(loads)), ""),
            BenchRow("run real-time factor, no view", med("none", "rtf"), "x", None,
                     Better.HIGHER),
            BenchRow("control loop CPU per simulated s, no view", med("none", "cpu"), "s/s")]
    for mode, label in (("closed", "view served, tab closed"),
                        ("browser", "view open in Chromium")):
        if mode not in modes:
            continue
        rtf, cpu = ratios(mode, "rtf"), ratios(mode, "cpu")
        rows += [
            BenchRow(f"RTF with / without, {label} (median)", float(np.median(rtf)), "",
                     0.95, Better.HIGHER),
            BenchRow(f"RTF with / without, {label} (lowest)", float(rtf.min()), ""),
            BenchRow(f"RTF with / without, {label} (highest)", float(rtf.max()), ""),
            BenchRow(f"control loop CPU per simulated s with / without, {label} (median)",
                     float(np.median(cpu)), "", 1.05),
            BenchRow(f"control loop CPU per simulated s with / without, {label} (spread)",
                     float(cpu.max() - cpu.min()), ""),
            BenchRow(f"publishing (loop thread CPU in offers) / control loop's CPU, {label}",
                     med(mode, "publish"), "%", 1.0),
            BenchRow(f"other threads' CPU / control loop's, {label}", med(mode, "feed"), "%",
                     1.0),
            BenchRow(f"view process CPU / control loop's, {label}", med(mode, "view"), "%"),
            BenchRow(f"states published per run, {label} (median)", med(mode, "frames"), "")]
    if browser is not None:
        rows += [BenchRow("browser CPU during the run, connected", med("browser", "browser"),
                          "cores"),
                 BenchRow("  of it the renderer process (scripts, layout, paint)",
                          kind("browser", "renderer"), "cores"),
                 BenchRow("  of it the GPU process (software WebGL, compositing)",
                          kind("browser", "gpu"), "cores"),
                 BenchRow("page's animation frames per second during the run",
                          med("browser", "page_fps"), "1/s")]
    if alone:
        rows += [BenchRow("browser CPU, page open, no run, arm still", alone["still"], "cores"),
                 BenchRow("browser CPU, page open, no run, arm moving", alone["moving"],
                          "cores")]
    if alternating:
        alt = np.array(alternating)
        rows += [BenchRow("RTF updated / held, alternating segments (median)",
                          float(np.median(alt[:, 0])), "", 0.95, Better.HIGHER),
                 BenchRow("  alternating segments: lowest", float(alt[:, 0].min()), ""),
                 BenchRow("  alternating segments: highest", float(alt[:, 0].max()), ""),
                 BenchRow("  control loop CPU per simulated s updated / held (median)",
                          float(np.median(alt[:, 1])), "", 1.05),
                 BenchRow("  alternating segments paired", float(len(alt)), "")]
    notes = (f"programs/pack.pdl --cycles {_cycles()} in lock-step, built as `vrc run` builds it "
             f"(with --view 0 for a view), {repeats} repeat(s), rotating order, ratios paired "
             "per repeat; the view runs in its own process and reads the state the control "
             "loop publishes in shared memory"
             + ("" if browser is not None else
                "; no chromium/playwright: no browser case, and the closed tab was never opened"))
    return BenchReport("view", tuple(rows), notes)
