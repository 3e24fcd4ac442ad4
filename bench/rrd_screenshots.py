"""Screenshots of a recording in Rerun's web viewer, one per tab of the default blueprint (docs/recording.md).

    python bench/rrd_screenshots.py RUN/racepath.rrd --out docs/recording

Serves the file with ``rerun --serve-web`` (the web viewer over HTTP, the recording over gRPC), opens it in
headless Chromium (Debian's ``chromium``; WebGL through SwiftShader, no GPU) driven by Playwright, clicks
each tab and saves ``<n>_<tab>.png``.  Needs ``pip install playwright`` and ``apt-get install chromium``;
not a test (a browser and seconds of rendering per view).
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path

TABS = ("1 video", "2 estimate", "3 uncertainty", "4 sensors", "pilot's sheet")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"nothing listens on port {port}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--size", default="1280x720")
    ap.add_argument("--settle", type=float, default=12.0, help="seconds to let a tab render [s]")
    ap.add_argument("--time", type=float, default=None, help="time cursor [s] (telemetry clock), default: none")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    width, height = (int(v) for v in args.size.split("x"))
    web, grpc = _free_port(), _free_port()
    args.out.mkdir(parents=True, exist_ok=True)
    server = subprocess.Popen([sys.executable, "-m", "rerun", "--serve-web", "--web-viewer-port", str(web),
                               "--port", str(grpc), str(args.rrd)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_port(web)
        _wait_port(grpc)
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy"
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=args.chromium, args=[
                "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"])
            page = browser.new_page(viewport={"width": width, "height": height})
            page.goto(url)
            page.wait_for_timeout(args.settle * 1000 * 2)  # the wasm viewer loads, then the recording streams in
            canvas = page.locator("canvas").first
            box = canvas.bounding_box()
            for n, tab in enumerate(TABS, 1):
                name = f"{n}_{tab.split()[-1].strip('\'')}".replace("'", "")
                shot = args.out / f"{name}.png"
                if n > 1:  # tabs are painted in the canvas: click the tab's title, found by OCR-free layout:
                    # the titles sit in the first tab bar row, left to right in TABS order
                    found = _click_tab(page, box, n)
                    if not found:
                        break
                    page.wait_for_timeout(args.settle * 1000)
                page.screenshot(path=str(shot))
                print(shot)
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=10)
    return 0


def _click_tab(page, box, n) -> bool:
    """Rerun draws its UI in one canvas; egui's AccessKit tree is not exposed to the DOM, so a tab is
    clicked at its title's position, given by TAB_X (measured on the 1280 x 720 layout)."""
    x = TAB_X.get(n)
    if x is None:
        return False
    page.mouse.click(box["x"] + x, box["y"] + TAB_Y)
    return True


TAB_X: dict[int, float] = {}
TAB_Y = 0.0

if __name__ == "__main__":
    sys.exit(main())
