"""The page's frame pacing: at most ``fps`` animation frames per second in the browser.

viser's client renders on demand, but every scene update opens a 250 ms window of continuous
frames, so a live arm (updates at several Hz) keeps the browser drawing as fast as it can. With
a GPU that costs little; with software WebGL (SwiftShader: remote desktops, headless browsers,
machines without a GPU driver) a frame of the page cost about 100 ms of CPU here with viser's
defaults (about 45 ms with the page's own adaptations, see :mod:`controller.view.client`), so the
tab takes every core it can get — from the simulation too. The page therefore paces its own
animation frames: a small script, delivered in a hidden same-origin ``<iframe srcdoc>`` of a
GUI HTML element (viser inserts HTML without running its scripts; an ``srcdoc`` frame runs its
own and may reach its parent), replaces the page's ``requestAnimationFrame`` by one that runs
the callbacks requested since the last frame together, at most once per ``1 / fps`` s, on the
browser's next real animation frame. Everything that animates (three.js through React Three
Fiber, camera damping) goes through it; nothing else in the client changes.

Under a software renderer (as :mod:`controller.view.client`'s script found it:
``window.__vrcClient.software``) the page draws at ``software_fps`` instead — by default
:data:`SOFTWARE_FPS`, half the view's default rate: each frame there is rasterized on the CPU
(measured here: the GPU process's CPU halves, about 0.45 → 0.25 cores with the arm moving), and
the arm is still followed by eye. ``window.__vrcPacing`` tells the rate in force (``fps``) and
the one asked for (``asked``), for tests.
"""

from __future__ import annotations

import html

__all__ = ["MAX_FPS", "MIN_FPS", "SOFTWARE_FPS", "pacing_html"]

MIN_FPS = 0.5
MAX_FPS = 60.0  # a browser's usual refresh rate: no pacing at all
SOFTWARE_FPS = 5.0  # frames per second by default where WebGL is rasterized on the CPU

# Runs in the iframe; ``P`` is the page's window. Installed once per page; a later frame of the
# same page (viser re-mounts GUI elements) only changes the rate.
_SCRIPT = """
(function () {
  var P = window.parent, asked = %(fps)r, soft = %(soft)r;
  var fps = (P.__vrcClient && P.__vrcClient.software) ? Math.min(asked, soft) : asked;
  if (P.__vrcPacing) { P.__vrcPacing.fps = fps; P.__vrcPacing.asked = asked; return; }
  var raf = P.requestAnimationFrame.bind(P);
  var state = {fps: fps, asked: asked, frames: 0};
  var queue = new Map(), next = 1, pending = false, last = -1e9;
  function run(ts) {
    var q = queue;
    queue = new Map();
    pending = false;
    last = P.performance.now();
    state.frames += 1;
    q.forEach(function (cb) { try { cb(ts); } catch (e) { P.console.error(e); } });
  }
  P.requestAnimationFrame = function (cb) {
    var id = next++;
    queue.set(id, cb);
    if (!pending) {
      pending = true;
      var wait = Math.max(0, last + 1000 / state.fps - P.performance.now());
      if (wait <= 0) { raf(run); } else { P.setTimeout(function () { raf(run); }, wait); }
    }
    return id;
  };
  P.cancelAnimationFrame = function (id) { queue.delete(id); };
  P.__vrcPacing = state;
})();
"""


def pacing_html(fps: float, software_fps: float | None = None) -> str:
    """The HTML of a viser GUI element that paces the page at ``fps`` frames per second, at
    most ``software_fps`` under a software renderer (None: no lower rate there); both clamped
    to [:data:`MIN_FPS`, :data:`MAX_FPS`]."""
    fps = min(max(float(fps), MIN_FPS), MAX_FPS)
    soft = fps if software_fps is None else min(max(float(software_fps), MIN_FPS), MAX_FPS)
    doc = f"<script>{_SCRIPT % {'fps': fps, 'soft': soft}}</script>"
    return (f'<iframe title="frame pacing" srcdoc="{html.escape(doc, quote=True)}" '
            'style="display:none" aria-hidden="true"></iframe>')
