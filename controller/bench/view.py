"""`vrc bench view`: does the 3-D view slow the lock-step run?

One program (three joint and linear moves on the puma560, full fidelity) runs in lock-step, as
fast as it can, three ways per repeat, interleaved so that machine noise hits all alike: without
a view; with the view served and no browser connected (a closed tab); and with the view open in
headless Chromium (Playwright driving the system browser, when both are installed). Real-time
factor = simulated s / wall s of ``ControlUnit.run``; the slowdowns are the medians' ratios. On a
shared machine those wall-clock ratios are noisy (and the browser itself competes for the cores),
so the CPU that the process's other threads (the view's sampler and server) spend, relative to
the control loop's own thread, is reported too: that is the view's cost in the simulator.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from vrc.controller.bench.report import BenchReport, BenchRow, Better

_PROGRAM = """PROGRAM viewbench
VAR a, b : POSITION
BEGIN
  a := POS(550, -150, 400, 0, 180, 0, '')
  b := POS(550, 150, 400, 0, 180, 0, '')
  MOVE TO a
  $LIN_SPD := 0.4
  MOVE LINEAR TO b
  MOVE JOINT TO {0, 45, -135, 0, -90, 0}
END viewbench
"""

_CHROMIUM_ARGS = ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]


def _run_once(program: Path, view_mode: str, browser) -> tuple[float, int, float]:
    """(real-time factor, view frames sent, CPU of the other threads / CPU of the control loop)
    of one run; view_mode none|closed|browser."""
    from vrc.controller.unit import ControlUnit, RunOptions
    from vrc.controller.view.live import LiveView, snapshot_of

    unit = ControlUnit(RunOptions(program=program), write=lambda _text: None)
    unit.load(program)
    view = page = None
    if view_mode != "none":
        view = LiveView(unit.robot, 0, "bench")
        view.attach(lambda: snapshot_of(unit))
        if view_mode == "browser":
            page = browser.new_page(viewport={"width": 800, "height": 600})
            page.goto(view.url, timeout=120_000)
            page.wait_for_selector("text=q [deg]", timeout=120_000)
    try:
        frames0 = view.frames if view is not None else 0
        t0, main0, proc0 = time.perf_counter(), time.thread_time(), time.process_time()
        summary = unit.run()
        wall = time.perf_counter() - t0
        main = time.thread_time() - main0
        others = time.process_time() - proc0 - main
        frames = (view.frames - frames0) if view is not None else 0
    finally:
        if page is not None:
            page.close()
        if view is not None:
            view.close()
    return summary.simulated_s / wall, frames, others / main


def run(quick: bool = False) -> BenchReport:
    """Measure; ``quick`` does one repeat."""
    repeats = 1 if quick else 3
    browser = pw = None
    chromium = shutil.which("chromium")
    if chromium is not None:
        try:
            from playwright.sync_api import sync_playwright

            pw = sync_playwright().start()
            browser = pw.chromium.launch(executable_path=chromium, args=_CHROMIUM_ARGS)
        except Exception:  # no playwright, or it cannot drive this browser: measure without
            browser = None
    modes = ("none", "closed", *(("browser",) if browser is not None else ()))
    factors: dict[str, list[float]] = {m: [] for m in modes}
    rates: list[float] = []
    cpu: dict[str, list[float]] = {m: [] for m in modes}
    with tempfile.TemporaryDirectory(prefix="vrc-bench-view-") as folder:
        program = Path(folder) / "viewbench.pdl"
        program.write_text(_PROGRAM, encoding="latin-1")
        try:
            for _ in range(repeats):
                for mode in modes:
                    rtf, frames, share = _run_once(program, mode, browser)
                    factors[mode].append(rtf)
                    cpu[mode].append(100 * share)
                    if mode == "browser":
                        rates.append(frames)
        finally:
            if browser is not None:
                browser.close()
            if pw is not None:
                pw.stop()
    med = {m: float(np.median(v)) for m, v in factors.items()}
    rows = [BenchRow("run real-time factor, no view", med["none"], "x", None, Better.HIGHER),
            BenchRow("run real-time factor, view served, no browser", med["closed"], "x", None,
                     Better.HIGHER),
            BenchRow("slowdown with a closed tab", 100 * (1 - med["closed"] / med["none"]), "%",
                     5.0),
            BenchRow("view threads' CPU / control loop's CPU, closed tab",
                     float(np.median(cpu["closed"])), "%", 5.0)]
    if "browser" in med:
        rows += [BenchRow("run real-time factor, view open in Chromium", med["browser"], "x",
                          None, Better.HIGHER),
                 BenchRow("slowdown with the view connected", 100 * (1 - med["browser"] /
                                                                     med["none"]), "%", 5.0),
                 BenchRow("view threads' CPU / control loop's CPU, connected",
                          float(np.median(cpu["browser"])), "%", 5.0),
                 BenchRow("view updates sent per run (median)", float(np.median(rates)), "")]
    notes = ("lock-step run of a 3-move program, full fidelity; interleaved repeats, medians; "
             "the view samples at <= 30 Hz on its own thread"
             + ("" if "browser" in med else "; no chromium/playwright: browser case skipped"))
    return BenchReport("view", tuple(rows), notes)
