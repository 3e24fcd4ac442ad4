"""Frames per second of the vision stage at 1280x720: decode only, decode + detection (the whole
per-frame path: segmentation, blobs, bearings), and the whole stage (tracks, passages, fixes).

    python bench/bench_vision.py [--video clip.mp4] [--frames N] [--no-threads]
    python bench/bench_vision.py --make DIR [--workers 2] [--size 640x360]   # render the evaluation clips
    python bench/bench_vision.py --score DIR                # score them: per design x light x lens

``--make`` renders every clip of :mod:`vision_clips` missing from ``DIR/clips`` (the races are simulated
into ``DIR/race_s<seed>`` first); run it with ``nice``, it takes hours at 1280x720.  ``--score`` runs the
vision stage on every rendered clip with and without telemetry and prints, per clip, passages found /
true, false passages, wrong gate, and the passage-time error RMS and max against the simulator's CG
crossing (passages.csv); tuning clips are marked.  Without telemetry a passage is found when its gate is
right: nothing in a video tells the lap (a clip of lap 2 looks like lap 1); ``lap?`` counts those of them
labelled with another lap than the simulator's.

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

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from vision.camera import Camera  # noqa: E402
from vision.decode import DecodeStats, iter_frames  # noqa: E402
from vision.params import TimingParams  # noqa: E402
from vision.stage import run_vision  # noqa: E402


def render_default(folder: Path) -> Path:
    from pipeline import cli
    from pipeline.sim.clip import render_clip

    race = folder / "race"
    assert cli.main(["simulate", "--out", str(race), "--seed", "1"]) == 0
    out = folder / "bench.mp4"
    render_clip(race, out, size=(1280, 720), fps=30.0, start=3.0, end=9.0)
    return out


def bench(video: Path, frames: int, threads: bool):
    """Rows (name, frames, wall s, CPU s) of one run: decode only, the whole stage without telemetry and,
    when the clip's sidecar names its simulated race (the evaluation clips, ``--make``), the telemetry pass
    of guided detection and the whole guided stage (the pass included), all on the same frames."""
    from pipeline.io.track import default_track_path, load_track
    from pipeline.stages.vision import course_of_track, pose_prior, telemetry_inputs

    meta = json.loads(video.with_suffix(".json").read_text()) if video.with_suffix(".json").is_file() else {}
    camera = Camera.from_dict(meta["camera"]) if "camera" in meta else Camera.default()
    offset = float(meta.get("video_offset", 0.0))
    rows = []
    n = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in iter_frames(video, offset, DecodeStats(), threads=threads):
        n += 1
        if n >= frames:
            break
    rows.append(("decode", n, time.perf_counter() - t0, time.process_time() - c0))
    race = Path(meta["race"]) if "race" in meta else None
    track = load_track(race / "gates.yaml" if race is not None else default_track_path())
    course = course_of_track(track)
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_vision(video, course, camera, offset, max_frames=frames)
    rows.append(("whole stage, no telemetry", res.stats.frames_decoded, time.perf_counter() - t0,
                 time.process_time() - c0))
    if race is not None:
        from pipeline.io.race_folder import load_race
        from pipeline.io.telemetry import load_telemetry

        r = load_race(race)
        tel = load_telemetry(r.telemetry_path, r.track)
        attitude, gps = telemetry_inputs(tel)
        end = meta["start"] + frames / float(meta["fps"])
        pose_prior(tel, until=end)  # compiles the filter kernels once (cached): not part of the timing
        t0, c0 = time.perf_counter(), time.process_time()
        pose, _ = pose_prior(tel, until=end)
        rows.append(("telemetry pass (Filter 3)", 0, time.perf_counter() - t0, time.process_time() - c0))
        res = run_vision(video, course, camera, offset, attitude=attitude, gps=gps, pose=pose, max_frames=frames)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        rows.append(("whole stage, guided", res.stats.frames_decoded, dt, dc))
        rows.append(("  of which per frame", res.stats.frames_decoded, dt - rows[-2][2], dc - rows[-2][3]))
    return rows, camera


MATCH_S = 0.5  # [s] a fix within this of a true passage is that passage's (gates are >= 3 s apart)


def score_clip(video: Path, race: Path, with_telemetry: bool, guided: bool = True) -> dict:
    """Fixes of one clip against the true passages inside it."""
    from pipeline.io.race_folder import load_race
    from pipeline.io.sidecar import video_offset_for
    from pipeline.io.telemetry import load_telemetry
    from pipeline.stages.vision import run_vision_stage

    r = load_race(race)
    meta = json.loads(video.with_suffix(".json").read_text())
    # a passage just after the last frame is still timed (extrapolated by up to max_extrapolation)
    reach = meta["end"] + TimingParams().max_extrapolation
    true = r.passages[(r.passages.time >= meta["start"]) & (r.passages.time <= reach)]
    tel = load_telemetry(r.telemetry_path, r.track) if with_telemetry else None
    t0 = time.perf_counter()
    out = run_vision_stage(video, r.track, tel, video_offset_for(video, None), guided=guided)
    seconds = time.perf_counter() - t0
    fixes = out.fixes
    found, wrong, false, lap_only, errors = 0, 0, 0, 0, []
    for f in fixes.itertuples():
        near = true[(true.time - f.time).abs() < MATCH_S]
        gate = near.gate_id == f.gate_id
        if near.empty:
            false += 1
        elif (gate & ((near.lap == f.lap) | (not with_telemetry))).any():
            # without telemetry nothing in a video tells the lap (the same gates in the same order every lap): a
            # passage is scored by its gate, its lap counted apart (``lap_only``)
            found += 1
            lap_only += int(not (near.lap[gate] == f.lap).any())
            errors.append(f.time - float(near.time.iloc[0]))
        else:
            wrong += 1
    e = np.array(errors)
    return {"true": len(true), "found": found, "false": false, "wrong": wrong, "lap_only": lap_only,
            "rms_ms": float(1e3 * np.sqrt(np.mean(e**2))) if e.size else float("nan"),
            "max_ms": float(1e3 * np.abs(e).max()) if e.size else float("nan"),
            "fps": meta["frames"] / seconds, "frames": meta["frames"], "guided": out.stats.get("guided", {})}


def score(folder: Path, modes=("guided", "attitude", "none")) -> None:
    """Per clip and mode: ``guided`` (telemetry-guided detection, the default with telemetry), ``attitude``
    (telemetry as attitude and GPS hints only, the detector unguided), ``none`` (no telemetry)."""
    import vision_clips as vc

    print(f"{'clip':<30} {'use':<6} {'telemetry':<9} {'found/true':>10} {'false':>5} {'wrong':>5} {'lap?':>4} "
          f"{'RMS ms':>7} {'max ms':>7} {'fps':>6}  guided candidates")
    for spec in vc.all_specs():
        video = vc.clip_path(folder / "clips", spec)
        if not video.is_file():
            print(f"{spec.name:<30} not rendered")
            continue
        for mode in modes:
            s = score_clip(video, folder / f"race_s{spec.seed}", mode != "none", mode == "guided")
            counts = ", ".join(f"{k}: {v}" for k, v in sorted(s["guided"].items()))
            print(f"{spec.name:<30} {'tuning' if spec.tuning else 'test':<6} {mode:<9} "
                  f"{s['found']:>4}/{s['true']:<5} {s['false']:>5} {s['wrong']:>5} {s['lap_only']:>4} "
                  f"{s['rms_ms']:7.2f} "
                  f"{s['max_ms']:7.2f} {s['fps']:6.1f}  {counts}", flush=True)


def make(folder: Path, workers: int, size: tuple[int, int]) -> None:
    from concurrent.futures import ProcessPoolExecutor

    import vision_clips as vc

    from pipeline import cli

    folder.mkdir(parents=True, exist_ok=True)
    for seed in vc.SEEDS:
        race = folder / f"race_s{seed}"
        if not (race / "truth_highrate.parquet").is_file():
            assert cli.main(["simulate", "--out", str(race), "--seed", str(seed)]) == 0
    todo = [s for s in vc.all_specs() if not vc.clip_path(folder / "clips", s).is_file()]
    with ProcessPoolExecutor(workers) as pool:
        for spec, path in zip(todo, pool.map(vc.render_spec, todo, [folder / "clips"] * len(todo),
                                             [folder] * len(todo), [size] * len(todo)), strict=True):
            print(f"{time.strftime('%H:%M:%S')} rendered {spec.name} -> {path}", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--video", help="clip (default: render one at 1280x720)")
    ap.add_argument("--frames", type=int, default=180)
    ap.add_argument("--no-threads", action="store_true", help="single-threaded decoding")
    ap.add_argument("--make", type=Path, help="render the evaluation clips into this folder")
    ap.add_argument("--score", type=Path, help="score the evaluation clips of this folder")
    ap.add_argument("--modes", default="guided,attitude,none",
                    help="--score: comma-separated modes (guided, attitude, none)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--size", default="1280x720", help="WxH of --make (evaluation: 1280x720; smaller for development)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "bench"))
    if args.make:
        w, h = (int(v) for v in args.size.lower().split("x"))
        make(args.make, args.workers, (w, h))
        return
    if args.score:
        score(args.score, tuple(args.modes.split(",")))
        return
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
        fps = f"{n / dt:8.1f} {cpu:8.2f} {n / cpu:8.1f}" if n else f"{'':8} {cpu:8.2f} {'':8}"
        print(f"{name:<30} {n:6d} {dt:8.2f} {fps}")
    dec = rows[0][1] / rows[0][2]
    for name, n, dt, _ in rows[1:]:
        if n:
            print(f"{name}: {n / dt / dec:.2f} x decode speed")
    print("fps/CPU: frames per second of process CPU time (all threads), i.e. per core if one were free")
    print(f"\nload average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (shared machine: taken under load)")


if __name__ == "__main__":
    main()
