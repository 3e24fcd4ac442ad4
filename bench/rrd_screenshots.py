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
    ap.add_argument("--t0", type=float, default=0.0, help="the recording's first time [s] (the demo's)")
    ap.add_argument("--t1", type=float, default=83.08, help="the recording's last time [s] (the demo's)")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    args = ap.parse_args(argv)
    from PIL import Image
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
            x0, x1, y = TIME_BAR  # the time cursor: dragged along the collapsed time panel's bar from its end
            page.mouse.move(x1, y)
            page.mouse.down()
            page.mouse.move(x0 + (x1 - x0) * (args.time - args.t0) / (args.t1 - args.t0), y, steps=20)
            page.mouse.up()
            page.mouse.click(*PAUSE)  # dragging the cursor starts playback: pause, every tab at the same time
            for n, (tab, x) in enumerate(TABS.items(), 1):
                page.mouse.click(x, TAB_Y)
                page.wait_for_timeout(1000 * args.settle)
                shot = args.out / f"{n}_{tab}.png"
                page.screenshot(path=str(shot))
                Image.open(shot).convert("RGB").quantize(colors=COLOURS).save(shot, optimize=True)  # small PNGs
                print(shot, f"{shot.stat().st_size / 1024:.0f} kB")
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=10)
    return 0


# Rerun draws its whole UI in one canvas (egui): there is no DOM to query, so the tabs and the time field
# are clicked where they are drawn in a WIDTH x HEIGHT window (read off a first screenshot; the tab bar
# follows the blueprint's tab titles; the collapsed time panel's bar spans the recording's time range).
WIDTH, HEIGHT = 1280, 720
TAB_Y = 50
TABS = {"video": 240, "estimate": 327, "uncertainty": 435, "sensors": 533, "pilot_sheet": 632}
TIME_BAR = (268.0, 1072.0, 706)  # x at t0, x at t1, y [px]
PAUSE = (26, 706)  # the play / pause button
COLOURS = 256  # palette of the saved PNGs (flat UI colours; 64 turned the magenta boxes grey)

if __name__ == "__main__":
    sys.exit(main())
