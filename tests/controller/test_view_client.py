"""The page the view serves: viser's own client with our script first in its ``<head>``
(controller/view/client.py). What the script does in a browser is tested in
tests/integration/test_view_browser.py; here: what is served, and that viser is left as it was."""

from __future__ import annotations

import urllib.request
from pathlib import Path

import pytest

viser = pytest.importorskip("viser")

STOCK = Path(viser.__file__).resolve().parent / "client" / "build"


def test_served_page_is_visers_with_our_script_first_in_head():
    from vrc.controller.view.client import client_script, served_root

    root = served_root(STOCK)
    assert root != STOCK and root.is_dir()
    ours = (root / "index.html").read_text(encoding="utf-8")
    stock = (STOCK / "index.html").read_text(encoding="utf-8")
    script = client_script()
    # exactly one insertion, right after <head>, and nothing else of viser's page changed
    assert ours.count(script) == 1
    assert ours.index(script) == stock.index("<head>") + len("<head>")
    assert ours.replace(script, "", 1) == stock
    # the same folder for every server of the process
    assert served_root(STOCK) == root
    # every other file of the client build is served as viser ships it
    assert sorted(p.name for p in STOCK.iterdir()) == sorted(p.name for p in root.iterdir())


def test_client_script_asks_for_the_pixel_ratio_given():
    from vrc.controller.view.client import SOFTWARE_DPR, client_script

    assert 0.0 < SOFTWARE_DPR <= 1.0
    assert "info.dpr = 0.5 *" in client_script(0.5)
    assert "info.dpr = 0.75 *" in client_script(0.75)
    assert client_script().startswith("<script>") and client_script().endswith("</script>")


def test_open_server_serves_our_page_and_restores_viser():
    from viser import infra
    from vrc.controller.view.client import client_script
    from vrc.controller.view.live import open_server

    stock_class = infra.WebsockServer
    server = open_server(0, "test")
    try:
        assert infra.WebsockServer is stock_class  # viser's class is back after construction
        url = f"http://127.0.0.1:{server.get_port()}/"
        with urllib.request.urlopen(url, timeout=30) as reply:  # loopback only
            page = reply.read().decode("utf-8")
        assert client_script() in page
        assert "window.__vrcClient" in page
        # a plain viser server made afterwards serves viser's page unchanged
        plain = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{plain.get_port()}/",
                                        timeout=30) as reply:
                assert "__vrcClient" not in reply.read().decode("utf-8")
        finally:
            plain.stop()
    finally:
        server.stop()


def test_unusable_client_build_serves_visers_folder(tmp_path):
    from vrc.controller.view import client

    broken = tmp_path / "build"
    broken.mkdir()
    (broken / "index.html").write_text("<html><body>no head here</body></html>")
    saved = client._root, client._failed
    client._root, client._failed = None, False
    try:
        assert client.served_root(broken) == broken  # served unchanged, no error
        assert client.served_root(broken) == broken
    finally:
        client._root, client._failed = saved
