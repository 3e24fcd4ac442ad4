"""Frames per second of the vision stage at 1280x720: decode only, decode + detection (the whole
per-frame path: segmentation, blobs, bearings), and the whole stage (tracks, passages, fixes).

    python bench/bench_vision.py [--video clip.mp4] [--frames N] [--no-threads] [--stages none,guided] [--against DIR]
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
sidecar.  Prints a table.  Issue 7's goal: >= 150 fps (5x real time at 30 fps) on 2 cores; issue 12's: the
whole guided stage (telemetry pass included) >= 0.5 x the decoder's speed (``x dec``, by wall and by CPU time).
``--stages guided`` skips the stage without telemetry; the guided per-frame path is also split by part (main
thread CPU, :data:`PARTS`).  ``--against DIR`` runs the same bench on another checkout's code (e.g. main's
worktree) in a subprocess, the two side by side in one table; ``--repeat N`` alternates the two N times and
keeps each figure's least time (the shared machine only ever adds).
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
# ``--against DIR`` runs this same bench in a subprocess on another checkout's code (its vision/ and pipeline/
# first on the path): the two columns of one table come from one run on the same clip and frames
CODE = Path(os.environ.get("RACEPATH_BENCH_CODE", ROOT))
sys.path.insert(0, str(CODE))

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


# the guided per-frame path's parts (module, function), timed inclusively in the main thread's CPU; nested:
# ``detect_blobs`` holds the walk (``whole_pylon``), the outline (``describe_blob``) and, where the detector adds
# them in detect_blobs, the sub-pixel ends (``subpixel_ends``)
PARTS = (("vision.stage", "predict"), ("vision.stage", "detect_blobs"), ("vision.detect", "exposure_hsv"),
         ("vision.detect", "scan_hsv"), ("vision.detect", "candidate_rois"), ("vision.detect", "_components"),
         ("vision.detect", "_merge_groups"), ("vision.detect", "whole_pylon"), ("vision.detect", "describe_blob"),
         ("vision.detect", "subpixel_ends"), ("vision.stage", "pylon_bearings"), ("vision.stage", "judge"),
         ("vision.stage", "passages_of"))


_UNTIMED: dict = {}  # (module, name) -> the function before it was wrapped (a repeat wraps it afresh)


def _timed_parts():
    """Wrap :data:`PARTS` with main-thread CPU accumulators; returns {name: [calls, CPU s]}."""
    import importlib

    acc = {}
    for mod, name in PARTS:
        m = importlib.import_module(mod)
        f = _UNTIMED.setdefault((mod, name), getattr(m, name, None))
        if f is None:
            continue
        acc[name] = [0, 0.0]

        def timed(*a, _f=f, _acc=acc[name], **k):
            c = time.thread_time()
            try:
                return _f(*a, **k)
            finally:
                _acc[0] += 1
                _acc[1] += time.thread_time() - c

        setattr(m, name, timed)
    return acc


def bench(video: Path, frames: int, threads: bool, stages=("none", "guided")):
    """Rows (name, frames, wall s, CPU s) of one run: decode only, the whole stage without telemetry
    (``stages`` "none") and, when the clip's sidecar names its simulated race (the evaluation clips, ``--make``;
    ``stages`` "guided"), the telemetry pass of guided detection and the whole guided stage (the pass included),
    all on the same frames; and the guided per-frame path's parts ({name: [calls, main-thread CPU s]})."""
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
    if "none" in stages:
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_vision(video, course, camera, offset, max_frames=frames)
        rows.append(("whole stage, no telemetry", res.stats.frames_decoded, time.perf_counter() - t0,
                     time.process_time() - c0))
    parts = {}
    if race is not None and "guided" in stages:
        from pipeline.io.race_folder import load_race
        from pipeline.io.telemetry import load_telemetry

        r = load_race(race)
        tel = load_telemetry(r.telemetry_path, r.track)
        attitude, gps = telemetry_inputs(tel)
        end = meta["start"] + frames / float(meta["fps"])
        pose_prior(tel, until=end)  # compiles the filter kernels once (cached): not part of the timing
        parts = _timed_parts()
        import vision.stage as vstage  # the timed names

        t0, c0 = time.perf_counter(), time.process_time()
        pose, _ = pose_prior(tel, until=end)
        rows.append(("telemetry pass (Filter 3)", 0, time.perf_counter() - t0, time.process_time() - c0))
        res = vstage.run_vision(video, course, camera, offset, attitude=attitude, gps=gps, pose=pose,
                                max_frames=frames)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        rows.append(("whole stage, guided", res.stats.frames_decoded, dt, dc))
        rows.append(("  of which per frame", res.stats.frames_decoded, dt - rows[-2][2], dc - rows[-2][3]))
        parts["fixes found"] = [len(res.fixes), 0.0]
    return rows, camera, parts


def print_bench(video: Path, camera, runs: dict) -> None:
    """One table of ``runs`` ({label: (rows, parts)}, the same clip and frames) side by side: wall, CPU, fps
    per CPU second, and each stage's speed against decoding, by wall time and by CPU time (the comparable
    figure on a shared machine)."""
    labels = list(runs)
    print(f"\nclip {video.name}  {camera.width}x{camera.height}")
    head = "".join(f" | {lab[:22]:>22} wall s  CPU s fps/CPU x dec wall x dec CPU" for lab in labels)
    print(f"{'stage':<28} {'frames':>6}{head}")
    names = [r[0] for r in runs[labels[0]][0]]
    for i, name in enumerate(names):
        n = runs[labels[0]][0][i][1]
        line = f"{name:<28} {n:6d}"
        for lab in labels:
            rows = runs[lab][0]
            _, n, dt, cpu = rows[i]
            dec = rows[0]
            if n:
                line += (f" | {'':>22} {dt:6.2f} {cpu:6.2f} {n / cpu:7.1f} {(n / dt) / (dec[1] / dec[2]):10.3f}"
                         f" {(n / cpu) / (dec[1] / dec[3]):9.3f}")
            else:
                line += f" | {'':>22} {dt:6.2f} {cpu:6.2f} {'':7} {'':10} {'':9}"
        print(line)
    if any(runs[lab][1] for lab in labels):
        print("\nguided per-frame path, main-thread CPU s by part (inclusive; calls)")
        keys = list(dict.fromkeys(k for lab in labels for k in runs[lab][1]))
        for k in keys:
            line = f"  {k:<26}"
            for lab in labels:
                calls, cpu = runs[lab][1].get(k, [0, float('nan')])
                line += f" | {lab[:14]:>14} {cpu:7.2f} s {calls:6d}"
            print(line)
    print("x dec: the stage's frames per second over decoding's (wall, or CPU: frames per CPU second)")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (shared machine: taken under load)")


MATCH_S = 0.5  # [s] a fix within this of a true passage is that passage's (gates are >= 3 s apart)


def score_clip(video: Path, race: Path, with_telemetry: bool, guided: bool = True) -> dict:
    """Fixes of one clip against the true passages inside it."""
    from pipeline.io.race_folder import load_race
    from pipeline.io.sidecar import video_offset_for
    from pipeline.io.telemetry import load_telemetry
    from pipeline.stages.vision import course_of_track, run_vision_stage
    from vision.passages import passage_horizon

    r = load_race(race)
    meta = json.loads(video.with_suffix(".json").read_text())
    # a passage just after the last frame is still timed (extrapolated by up to the widest gate's horizon)
    reach = meta["end"] + passage_horizon(max(g.width for g in course_of_track(r.track).gates.values()),
                                          TimingParams())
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


def score(folder: Path, modes=("guided", "attitude", "none"), only=frozenset()) -> None:
    """Per clip and mode: ``guided`` (telemetry-guided detection, the default with telemetry), ``attitude``
    (telemetry as attitude and GPS hints only, the detector unguided), ``none`` (no telemetry).  ``only``: these
    clip names (all when empty)."""
    import vision_clips as vc

    print(f"{'clip':<30} {'use':<6} {'telemetry':<9} {'found/true':>10} {'false':>5} {'wrong':>5} {'lap?':>4} "
          f"{'RMS ms':>7} {'max ms':>7} {'fps':>6}  guided candidates")
    for spec in vc.all_specs():
        if only and spec.name not in only:
            continue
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
    ap.add_argument("--stages", default="none,guided", help="stages besides decoding: none (no telemetry), guided")
    ap.add_argument("--against", type=Path, help="also run the bench on this checkout's code (e.g. main's worktree)"
                                                 " in a subprocess: both side by side, the same clip and frames")
    ap.add_argument("--repeat", type=int, default=1, help="runs (alternating with --against's): the least time kept")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # --against's subprocess
    ap.add_argument("--make", type=Path, help="render the evaluation clips into this folder")
    ap.add_argument("--score", type=Path, help="score the evaluation clips of this folder")
    ap.add_argument("--modes", default="guided,attitude,none",
                    help="--score: comma-separated modes (guided, attitude, none)")
    ap.add_argument("--only", default="", help="--score: comma-separated clip names (all when empty)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--size", default="1280x720", help="WxH of --make (evaluation: 1280x720; smaller for development)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "bench"))
    if args.make:
        w, h = (int(v) for v in args.size.lower().split("x"))
        make(args.make, args.workers, (w, h))
        return
    if args.score:
        score(args.score, tuple(args.modes.split(",")), frozenset(filter(None, args.only.split(","))))
        return
    stages = tuple(args.stages.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        if args.video:
            video = Path(args.video)
        else:
            print("simulating and rendering a 1280x720 clip (telemetry 3-9 s) ...", flush=True)
            video = render_default(Path(tmp))
        runs: dict = {}
        for _ in range(args.repeat):  # alternately, the least disturbed (smallest) figure of each kept
            if args.against:
                import subprocess

                cmd = [sys.executable, str(Path(__file__).resolve()), "--video", str(video), "--frames",
                       str(args.frames), "--stages", args.stages, "--json"]
                cmd += ["--no-threads"] if args.no_threads else []
                env = dict(os.environ, RACEPATH_BENCH_CODE=str(args.against.resolve()))
                out = subprocess.run(cmd, env=env, cwd=str(args.against), check=True, capture_output=True, text=True)
                rows, parts = json.loads(out.stdout.strip().splitlines()[-1])
                _keep_least(runs, f"{args.against.name} (against)", [tuple(r) for r in rows], parts)
            rows, camera, parts = bench(video, args.frames, not args.no_threads, stages)
            if args.json:
                print(json.dumps([rows, parts]))
                return
            _keep_least(runs, f"{CODE.name} (this)", rows, parts)
    print_bench(video, camera, runs)


def _keep_least(runs: dict, label: str, rows, parts) -> None:
    """Per row the smallest wall and CPU time of the repeats, per part the smallest CPU (a shared machine only
    ever adds time)."""
    if label not in runs:
        runs[label] = (list(rows), {k: list(v) for k, v in parts.items()})
        return
    old_rows, old_parts = runs[label]
    runs[label] = ([(a[0], a[1], min(a[2], b[2]), min(a[3], b[3])) for a, b in zip(old_rows, rows, strict=True)],
                   {k: [v[0], min(v[1], parts[k][1])] for k, v in old_parts.items()})


if __name__ == "__main__":
    main()
