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
    ap.add_argument("--settle", type=float, default=10.0, help="seconds to let a tab render [s]")
    ap.add_argument("--time", type=float, default=3.7, help="time cursor [s] (telemetry clock)")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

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
            page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
            page.goto(url)
            page.wait_for_timeout(3000 * args.settle)  # the wasm viewer loads, then the recording streams in
            page.mouse.click(RULER_X0 + RULER_PX_PER_S * args.time, RULER_Y)  # the time cursor
            for n, (tab, x) in enumerate(TABS.items(), 1):
                page.mouse.click(x, TAB_Y)
                page.wait_for_timeout(1000 * args.settle)
                shot = args.out / f"{n}_{tab}.png"
                page.screenshot(path=str(shot))
                print(shot)
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=10)
    return 0


# Rerun draws its whole UI in one canvas (egui): there is no DOM to query, so the tabs and the time ruler
# are clicked where they are drawn in a WIDTH x HEIGHT window (read off the first screenshot; the tab bar
# follows the blueprint's tab titles, the ruler the recording's 83 s demo race).
WIDTH, HEIGHT = 1280, 720
TAB_Y = 50
TABS = {"video": 240, "estimate": 327, "uncertainty": 435, "sensors": 533, "pilot_sheet": 632}
RULER_X0, RULER_PX_PER_S, RULER_Y = 224.0, 12.58, 613

if __name__ == "__main__":
    sys.exit(main())
