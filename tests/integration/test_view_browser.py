"""The 3-D view in a real browser: Debian's Chromium, headless, software WebGL, driven by
Playwright (the system browser; Playwright downloads nothing).

- `vrc run --realtime --view`: the joint values on the page change as the program moves the arm,
  and the page draws no faster than the display rate (its animation frames are paced);
- `vrc pendant --view`: pressing the page's J1 "+" button jogs the arm by the jog step, and the
  terminal shows that the line went through the pendant's command path;
- the page's own script (controller/view/client.py): under this software WebGL the run's 3-D
  canvas has no antialiasing and a lower pixel ratio; the pendant's page, opened with a GPU's
  renderer name (the WebGL debug string faked before the page's scripts run), keeps viser's
  defaults.

Screenshots go to $VRC_VIEW_SHOTS (default: the test's temporary folder). Bounded by time-outs;
they assert behaviour, never timing.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from vrc.controller.view.client import SOFTWARE_DPR
from vrc.controller.view.live import DEFAULT_FPS
from vrc.controller.view.pacing import SOFTWARE_FPS

from tests.integration.conftest import PROGRAMS

CHROMIUM = shutil.which("chromium")  # an executable one only (a bare host hides it)
pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(CHROMIUM is None,
                       reason="Debian's chromium is not installed (apt-get install chromium)"),
]
sync_api = pytest.importorskip("playwright.sync_api",
                               reason="the playwright package is not installed")

ARGS = ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]
LOAD_TIMEOUT_MS = 120_000  # a shared 2-core machine with software WebGL is slow
# the timestamps [ms] of six successive animation frames of the page
FRAME_STAMPS = """() => new Promise(done => {
  const stamps = [];
  const frame = ts => { stamps.push(ts); if (stamps.length < 6) requestAnimationFrame(frame);
                        else done(stamps); };
  requestAnimationFrame(frame);
})"""
# the WebGL canvas of viser's scene (the page's other canvases are 2-D overlays)
CANVAS = """() => {
  for (const c of document.querySelectorAll('canvas')) {
    if (c.width === 0 || c.clientWidth === 0) continue;  // (asking would make it a WebGL one)
    const gl = c.getContext('webgl2');
    if (gl)
      return {width: c.width, css: c.clientWidth, antialias: gl.getContextAttributes().antialias,
              samples: gl.getParameter(gl.SAMPLES)};
  }
  return null;
}"""
# the renderer name as a page on a GPU would read it
FAKE_GPU = """(() => {
  for (const P of [WebGLRenderingContext.prototype, WebGL2RenderingContext.prototype]) {
    const get = P.getParameter;
    P.getParameter = function (p) {  // 0x9246: UNMASKED_RENDERER_WEBGL
      return p === 0x9246 ? 'ANGLE (NVIDIA GeForce)' : get.call(this, p);
    };
  }
})();"""



def _shots(tmp_path: Path) -> Path:
    folder = Path(os.environ.get("VRC_VIEW_SHOTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, timeout=60_000)
        yield b
        b.close()


class Vrc:
    """`vrc ARGS` in the background; :attr:`url` is the page it announces on stderr."""

    def __init__(self, *argv: str, stdin: bool = False):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "vrc.controller.cli", *argv], text=True,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.stderr: list[str] = []
        found = threading.Event()
        self.url = ""

        def read() -> None:
            for line in self.proc.stderr:
                self.stderr.append(line)
                m = re.search(r"view: (http://127\.0\.0\.1:\d+/)", line)
                if m and not self.url:
                    self.url = m.group(1)
                    found.set()
            found.set()

        threading.Thread(target=read, daemon=True).start()
        found.wait(timeout=120)
        assert self.url, "".join(self.stderr)

    def stop(self, stdin_text: str | None = None) -> str:
        """End the process (through stdin, else Ctrl-C); returns its standard output."""
        try:
            if stdin_text is not None:
                out, _ = self.proc.communicate(stdin_text, timeout=120)
                return out
            self.proc.send_signal(signal.SIGINT)
            out, _ = self.proc.communicate(timeout=60)
            return out
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.communicate()[0]


def _joints(page) -> np.ndarray | None:
    """The joint values (deg) of the page's status table, or None before it is shown."""
    text = page.evaluate("document.body.innerText")
    values = re.findall(r"^J(\d)\s+(-?\d+\.\d+)\s+[+-]\d+\.\d+$", text, flags=re.M)
    return np.array([float(v) for _j, v in values]) if values else None


def _wait(page, condition, timeout_s: float, what: str):
    """Poll ``condition()`` every 0.5 s of the browser's clock until it returns a truthy value."""
    for _ in range(int(2 * timeout_s)):
        value = condition()
        if value is not None and value is not False:
            return value
        page.wait_for_timeout(500)
    raise AssertionError(f"timed out waiting for {what}")


def _open(browser, url: str, init_script: str | None = None):
    page = browser.new_page(viewport={"width": 1000, "height": 760})
    if init_script is not None:
        page.add_init_script(init_script)
    page.goto(url, timeout=LOAD_TIMEOUT_MS)
    page.wait_for_selector("text=q [deg]", timeout=LOAD_TIMEOUT_MS)
    return page


def test_run_view_follows_the_arm(browser, tmp_path):
    # 40 cycles (2 min of motion): on a loaded machine the page may take tens of seconds to
    # load, and the arm must still be moving then; the test ends the run once it has moved
    vrc = Vrc("run", str(PROGRAMS / "pack.pdl"), "--realtime", "--cycles", "40", "--view", "0")
    try:
        page = _open(browser, vrc.url)
        first = _wait(page, lambda: _joints(page), 60, "the joint table")
        assert first.size == 6
        moved = _wait(page, lambda: (lambda j: j if j is not None and
                                     np.abs(j - first).max() > 1.0 else None)(_joints(page)),
                      120, "the joint values to change")
        # the page's animation frames come no faster than the display rate (browser's clock),
        # which under this software renderer is the lower SOFTWARE_FPS by default
        pacing = page.evaluate("window.__vrcPacing")
        assert (pacing["fps"], pacing["asked"]) == (SOFTWARE_FPS, DEFAULT_FPS)
        stamps = page.evaluate(FRAME_STAMPS)
        assert len(stamps) == 6
        assert min(np.diff(stamps)) >= 0.8 * 1000.0 / SOFTWARE_FPS, stamps
        text = page.evaluate("document.body.innerText")
        assert "program pack" in text and "RUNNING" in text
        assert re.search(r"line \d+", text)
        # this browser rasterizes WebGL in software: the page's script (controller/view/client.py)
        # dropped antialiasing and drew the canvas at SOFTWARE_DPR of the page's pixels
        info = page.evaluate("window.__vrcClient")
        assert info["software"] is True and "swiftshader" in info["renderer"].lower()
        canvas = _wait(page, lambda: page.evaluate(CANVAS), 60, "the 3-D canvas")
        assert canvas["antialias"] is False and canvas["samples"] == 0
        assert canvas["width"] == pytest.approx(SOFTWARE_DPR * canvas["css"], abs=1.0)
        assert f"fixedDpr={SOFTWARE_DPR:g}" in page.url
        page.screenshot(path=str(_shots(tmp_path) / "run_view.png"))
        assert np.abs(moved - first).max() > 1.0
        page.close()
    finally:
        vrc.stop()


def test_web_pendant_button_jogs_the_arm(browser, tmp_path):
    vrc = Vrc("pendant", "--view", "0", stdin=True)
    try:
        # as a browser with a GPU would see it: the page's script keeps viser's defaults
        page = _open(browser, vrc.url, FAKE_GPU)
        info = page.evaluate("window.__vrcClient")
        assert info["software"] is False and "NVIDIA" in info["renderer"]
        canvas = _wait(page, lambda: page.evaluate(CANVAS), 60, "the 3-D canvas")
        assert canvas["antialias"] is True and canvas["samples"] > 0
        assert canvas["width"] >= 0.75 * canvas["css"]  # viser's own (adaptive) pixel ratio
        assert "fixedDpr" not in page.url
        assert page.evaluate("window.__vrcPacing.fps") == DEFAULT_FPS  # (a GPU: the full rate)
        before = _wait(page, lambda: _joints(page), 60, "the joint table")
        plus = page.locator("xpath=//label[normalize-space()='J1']/../../following-sibling::div"
                            "//button[normalize-space()='+']")
        plus.click(timeout=60_000)
        after = _wait(page, lambda: (lambda j: j if j is not None and
                                     abs(j[0] - before[0] - 5.0) < 0.2 else None)(_joints(page)),
                      120, "J1 to move by the 5° jog step")
        np.testing.assert_allclose(after[1:], before[1:], atol=0.2)  # only J1 jogged
        page.screenshot(path=str(_shots(tmp_path) / "pendant_jog.png"))
        page.close()
    finally:
        out = vrc.stop("status\nquit\n")
    # the web line went through the pendant's command path, as a typed line would
    assert "vrc> jog J1 +   (web)" in out, out
    status = [line for line in out.splitlines() if line.startswith("drives ON")]
    assert status and re.search(r"\| J\s+5\.00\s", status[-1]), status

