"""Frames per second of the vision stage at 1280x720: decode only, decode + segmentation, and
decode + detection (the whole per-frame path), on a given clip or a generated one.

    python bench/bench_vision.py [--video clip.mp4] [--frames N] [--threads]

Prints a table.  The goal of issue 7: >= 150 fps (5x real time at 30 fps) on a 2-core machine.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from vision.camera import Camera  # noqa: E402
from vision.decode import DecodeStats, iter_frames  # noqa: E402
from vision.detect import detect_blobs, planes_from_yuv  # noqa: E402
from vision.params import DetectorParams  # noqa: E402
from vision.stage import frame_observations  # noqa: E402


def synthetic_clip(path: Path, frames: int) -> None:
    from vision_synth import Flight, Gate, Scene, encode

    cam = Camera.default((1280, 720))
    flight = Flight(t_cross=frames / 30.0 * 0.8)
    gates = [Gate("G1", "blue", (0.0, -7.0), (0.0, 7.0)), Gate("G2", "red", (400.0, 15.0), (400.0, 28.0))]
    scene = Scene(cam, gates, flight)
    encode([scene.draw(i / 30.0)[0] for i in range(frames)], path)


def run(video: Path, frames: int, threads: bool):
    p = DetectorParams()
    cam = Camera.default((1280, 720))
    rows = []
    for name in ("decode", "decode + planes", "decode + blobs", "decode + detection (attitude)"):
        stats = DecodeStats()
        n = 0
        t0 = time.perf_counter()
        for fr in iter_frames(video, 0.0, stats, threads=threads):
            if name != "decode":
                planes = planes_from_yuv(fr.y, fr.u, fr.v, fr.full_range)
                if name == "decode + blobs":
                    detect_blobs(planes, ["blue", "red"], p)
                elif name.startswith("decode + detection"):
                    frame_observations(planes, ["blue", "red"], cam, (0.35, 0.04, 0.03), fr.time, fr.index, p, None)
            n += 1
            if n >= frames:
                break
        dt = time.perf_counter() - t0
        rows.append((name, n, dt, n / dt))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--video", help="1280x720 clip (default: a generated synthetic one)")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--no-threads", action="store_true", help="single-threaded decoding")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(args.video) if args.video else Path(tmp) / "bench.mp4"
        if not args.video:
            print(f"generating a {args.frames}-frame 1280x720 synthetic clip ...", flush=True)
            synthetic_clip(video, args.frames)
        rows = run(video, args.frames, not args.no_threads)
    print(f"\n{'stage':<32} {'frames':>6} {'seconds':>8} {'fps':>8}")
    for name, n, dt, fps in rows:
        print(f"{name:<32} {n:6d} {dt:8.2f} {fps:8.1f}")
    try:
        import os

        print(f"\nload average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (shared machine)")
    except OSError:
        pass
    _ = np


if __name__ == "__main__":
    main()
