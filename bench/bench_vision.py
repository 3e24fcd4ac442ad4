"""Frames per second of the vision stage at 1280x720: decode only, decode + detection (the whole
per-frame path: segmentation, blobs, bearings), and the whole stage (tracks, passages, fixes).

    python bench/bench_vision.py [--video clip.mp4] [--frames N] [--no-threads]

Without ``--video`` it simulates the seed-1 race and renders telemetry 3-9 s (G1 and G2) at
1280x720 with the project's renderer (a minute or two).  The camera comes from the clip's
sidecar.  Prints a table.  Issue 7's goal: >= 150 fps (5x real time at 30 fps) on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from vision.camera import Camera  # noqa: E402
from vision.decode import DecodeStats, iter_frames  # noqa: E402
from vision.params import DetectorParams  # noqa: E402
from vision.planes import planes_from_yuv  # noqa: E402
from vision.stage import frame_observations, run_vision  # noqa: E402


def render_default(folder: Path) -> Path:
    from pipeline import cli
    from pipeline.sim.clip import render_clip

    race = folder / "race"
    assert cli.main(["simulate", "--out", str(race), "--seed", "1"]) == 0
    out = folder / "bench.mp4"
    render_clip(race, out, size=(1280, 720), fps=30.0, start=3.0, end=9.0)
    return out


def bench(video: Path, frames: int, threads: bool):
    meta = video.with_suffix(".json")
    camera = Camera.from_dict(json.loads(meta.read_text())["camera"]) if meta.is_file() else Camera.default()
    p = DetectorParams()
    rows = []
    for name in ("decode", "decode + detection"):
        n = 0
        t0, c0 = time.perf_counter(), time.process_time()
        for fr in iter_frames(video, 0.0, DecodeStats(), threads=threads):
            if name != "decode":
                planes = planes_from_yuv(fr.y, fr.u, fr.v, fr.full_range)
                frame_observations(planes, ["blue", "red"], camera, (0.0, 0.0, 0.0), fr.time, fr.index, p, None)
            n += 1
            if n >= frames:
                break
        rows.append((name, n, time.perf_counter() - t0, time.process_time() - c0))
    from pipeline.io.track import default_track_path, load_track
    from pipeline.stages.vision import course_of_track

    course = course_of_track(load_track(default_track_path()))
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_vision(video, course, camera, max_frames=frames)
    rows.append(("whole stage (no telemetry)", res.stats.frames_decoded, time.perf_counter() - t0,
                 time.process_time() - c0))
    return rows, camera


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--video", help="clip (default: render one at 1280x720)")
    ap.add_argument("--frames", type=int, default=180)
    ap.add_argument("--no-threads", action="store_true", help="single-threaded decoding")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if args.video:
            video = Path(args.video)
        else:
            print("simulating and rendering a 1280x720 clip (telemetry 3-9 s) ...", flush=True)
            video = render_default(Path(tmp))
        rows, camera = bench(video, args.frames, not args.no_threads)
    print(f"\nclip {video.name}  {camera.width}x{camera.height}")
    print(f"{'stage':<30} {'frames':>6} {'wall s':>8} {'fps':>8} {'CPU s':>8} {'fps/CPU':>8}")
    for name, n, dt, cpu in rows:
        print(f"{name:<30} {n:6d} {dt:8.2f} {n / dt:8.1f} {cpu:8.2f} {n / cpu:8.1f}")
    print("fps/CPU: frames per second of process CPU time (all threads), i.e. per core if one were free")
    print(f"\nload average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (shared machine: taken under load)")


if __name__ == "__main__":
    main()
