"""The page as the view serves it: viser's own client with one script of ours run first.

Where the browser has no GPU (headless browsers, remote desktops, virtual machines: WebGL on a
software rasterizer such as SwiftShader or llvmpipe) nearly all of the page's cost is
rasterizing its frames on the CPU, and two of viser's defaults dominate it: 4× multisample
antialiasing (about 40 % of a frame there) and the canvas's pixel ratio. Both are fixed when the
page creates its WebGL context, before anything the server sends can run, so the script has to
come with the page itself: it is put into the ``<head>`` of a copy of viser's ``index.html``
(in a temporary folder, made when the first server opens; the repository ships no part of
viser) and runs before viser's own scripts. With a software renderer only, it

- asks for WebGL contexts without antialiasing (``antialias: false``), and
- draws the 3-D canvas at :data:`SOFTWARE_DPR` × the screen's pixel ratio, through viser's own
  ``fixedDpr`` page parameter (unless the address already gives one).

With a GPU it changes nothing. ``window.__vrcClient`` tells what it found (``software``: bool,
``renderer``: the WebGL renderer string, ``dpr``: the pixel ratio asked for or null), for tests.
Anything unexpected (another viser layout, no ``index.html``) serves viser's client unchanged.
"""

from __future__ import annotations

import atexit
import contextlib
import shutil
import tempfile
import threading
from pathlib import Path

__all__ = ["SOFTWARE_DPR", "client_script", "our_client", "served_root"]

# canvas pixels per CSS pixel (times the screen's ratio) under software WebGL: viser's adaptive
# pixel ratio settles at 0.75 there anyway (its frame rate is far below its threshold); 0.5 is a
# quarter of the pixels of a full-resolution canvas, and the arm is still drawn sharply enough
SOFTWARE_DPR = 0.5

# Runs before viser's client. Known software renderers: the same names viser's own warning
# looks for (its "Software WebGL rendering detected" notification).
_SCRIPT = """
(function () {
  var info = {software: false, renderer: "", dpr: null};
  window.__vrcClient = info;
  try {
    var probe = document.createElement("canvas");
    var gl = probe.getContext("webgl2") || probe.getContext("webgl");
    if (!gl) { return; }
    var ext = gl.getExtension("WEBGL_debug_renderer_info");
    info.renderer = String(ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : "");
    var lose = gl.getExtension("WEBGL_lose_context");
    if (lose) { lose.loseContext(); }
  } catch (e) { return; }
  info.software = /swiftshader|llvmpipe|softpipe|software/i.test(info.renderer);
  if (!info.software) { return; }
  var getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (kind, options) {
    if (kind === "webgl2" || kind === "webgl") {
      options = Object.assign({}, options || {}, {antialias: false});
    }
    return getContext.call(this, kind, options);
  };
  var url = new URL(window.location.href);
  if (!url.searchParams.has("fixedDpr")) {
    info.dpr = %(dpr)r * (window.devicePixelRatio || 1);
    url.searchParams.set("fixedDpr", String(info.dpr));
    window.history.replaceState(window.history.state, "", url.toString());
  } else {
    info.dpr = parseFloat(url.searchParams.get("fixedDpr"));
  }
})();
"""

_lock = threading.Lock()
_root: Path | None = None
_failed = False


def client_script(dpr: float = SOFTWARE_DPR) -> str:
    """The ``<script>`` element put first into the page's ``<head>``; ``dpr``: canvas pixel
    ratio relative to the screen's under software WebGL (> 0)."""
    return f"<script>{_SCRIPT % {'dpr': float(dpr)}}</script>"


def _build(stock: Path, folder: Path) -> None:
    page = (stock / "index.html").read_text(encoding="utf-8")
    head = page.find("<head>")
    if head < 0:
        raise ValueError("viser's index.html has no <head>")
    cut = head + len("<head>")
    for entry in stock.iterdir():  # anything else the client loads, as viser ships it
        if entry.name != "index.html":
            target = folder / entry.name
            if entry.is_dir():
                shutil.copytree(entry, target)
            else:
                shutil.copy2(entry, target)
    (folder / "index.html").write_text(page[:cut] + client_script() + page[cut:],
                                       encoding="utf-8")


def served_root(stock: Path) -> Path:
    """The folder to serve instead of viser's client build ``stock``: a copy with our script
    (made once per process, removed at exit), or ``stock`` itself if that cannot be made."""
    global _root, _failed
    with _lock:
        if _root is not None:
            return _root
        if _failed:
            return stock
        folder = Path(tempfile.mkdtemp(prefix="vrc-view-client-"))
        try:
            _build(stock, folder)
        except (OSError, ValueError, UnicodeError):
            _failed = True
            shutil.rmtree(folder, ignore_errors=True)
            return stock
        atexit.register(shutil.rmtree, folder, True)
        _root = folder
        return folder


@contextlib.contextmanager
def our_client():
    """While open, viser servers made in this process serve :func:`served_root`'s page.

    viser names its client folder only inside ``ViserServer.__init__``; this swaps the class
    that receives it (``viser.infra.WebsockServer``) for the duration, so it must wrap the
    construction of the server (on one thread at a time; :func:`controller.view.live.open_server`
    holds a lock)."""
    from viser import infra

    stock_class = infra.WebsockServer

    class _Served(stock_class):
        def __init__(self, *args, http_server_root: Path | None = None, **kwargs):
            if http_server_root is not None:
                http_server_root = served_root(Path(http_server_root))
            super().__init__(*args, http_server_root=http_server_root, **kwargs)

    infra.WebsockServer = _Served
    try:
        yield
    finally:
        infra.WebsockServer = stock_class
