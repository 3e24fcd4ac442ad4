"""Rendering speed of the cockpit video (frames/s), per stage and end to end with encoding.

    python bench/bench_render.py [--race DIR] [--size 1280x720] [--frames 60] [--start 3]

Without --race it simulates seed 1 of the embedded track (racepath simulate).  Figures are
wall-clock and CPU time of this process: on a shared machine they depend on the load.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pipeline.io.track import load_track  # noqa: E402
from pipeline.sim.clip import load_truth_poses, pylons_of_track  # noqa: E402
from pipeline.sim.cockpit.pose import interpolate_poses  # noqa: E402
from pipeline.sim.cockpit.renderer import Renderer  # noqa: E402
from pipeline.sim.cockpit.video import H264Writer  # noqa: E402
from vision.camera import Camera  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--race", default=None)
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--start", type=float, default=3.0)
    parser.add_argument("--fps", type=float, default=30.0)
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    tmp = tempfile.TemporaryDirectory()
    race = Path(args.race) if args.race else Path(tmp.name) / "race"
    if not args.race:
        from pipeline.cli import main as cli

        cli(["simulate", "--out", str(race), "--seed", "1"])
    truth = load_truth_poses(race)
    times = args.start + np.arange(args.frames) / args.fps
    pos, quat, rates = interpolate_poses(
        truth["time"].to_numpy(),
        truth[["x_E", "y_E", "z_E"]].to_numpy(),
        truth[["e0", "e1", "e2", "e3"]].to_numpy(),
        times,
    )
    wall, cpu = time.perf_counter(), time.process_time()
    renderer = Renderer(Camera.default(size), pylons_of_track(load_track(race / "gates.yaml")))
    init = (time.perf_counter() - wall, time.process_time() - cpu)

    def timed(fn):
        w, c = time.perf_counter(), time.process_time()
        for k in range(args.frames):
            fn(k)
        return (time.perf_counter() - w) / args.frames, (time.process_time() - c) / args.frames

    stages = {
        "scene (sky, ground, pylons)": timed(lambda k: renderer.scene(pos[k], quat[k])),
        "render (+ blur, glare, canopy, noise, truth)": timed(lambda k: renderer.render(pos[k], quat[k], rates[k])),
    }
    frames = [renderer.render(pos[k], quat[k], rates[k]).image for k in range(min(args.frames, 30))]
    with H264Writer(Path(tmp.name) / "b.mp4", args.fps, size) as writer:
        stages["encode (libx264 veryfast, crf 23)"] = timed(lambda k: writer.write(frames[k % len(frames)]))
    with H264Writer(Path(tmp.name) / "c.mp4", args.fps, size) as writer:
        stages["end to end (render + encode)"] = timed(
            lambda k: writer.write(renderer.render(pos[k], quat[k], rates[k]).image)
        )
    print(f"render benchmark {size[0]}x{size[1]}, {args.frames} frames of the race from t = {args.start} s")
    print(f"init (texture, rays, flow fields): {init[0]:.1f} s wall, {init[1]:.1f} s CPU")
    print(f"{'stage':46s} {'ms/frame wall':>14s} {'ms/frame CPU':>13s} {'frames/s wall':>14s}")
    for name, (w, c) in stages.items():
        print(f"{name:46s} {1000 * w:14.1f} {1000 * c:13.1f} {1 / w:14.1f}")
    w = stages["end to end (render + encode)"][0]
    print(f"a 70 s race at {args.fps:g} fps ({int(70 * args.fps)} frames): {70 * args.fps * w / 60:.1f} min wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
