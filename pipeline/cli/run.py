"""racepath run: vision, the 12 variants of the paper's Table 1, evaluation, Rerun recording and report.

    racepath run --telemetry T [--video V [--camera C] [--video-offset S|auto]] [--fixes F]
                 --gates gates.yaml --out DIR [--variants KEY ...] [--truth RACE_DIR]
                 [--sensors SPECS] [--jobs N] [--spawn]

Without a video and a fixes file only the variants without camera fixes run (the report
says so).  Camera fixes come from the video, from a fixes file (passages timed by hand or
by a timing system: pipeline.io.fixes.read_fixes), or both (the file wins per passage).

Every input is loaded and validated before anything is written; outputs are
published atomically into DIR (pipeline.stages.job).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np

from pipeline.errors import RacepathError
from pipeline.io.sensor_specs import load_specs
from pipeline.io.track import default_track_path, load_track
from pipeline.stages.progress import stage
from pipeline.stages.results import VARIANT_BY_KEY, VARIANTS, VisionOutput

HELP = "Reconstruct the flight path from telemetry + cockpit video: 12 variants, Table 1, .rrd and report."


def add_common(parser) -> None:
    """Options shared with ``racepath demo``."""
    keys = ", ".join(v.key for v in VARIANTS)
    parser.add_argument("--variants", nargs="+", metavar="KEY", default=None,
                        help=f"variants to run (default: all 12): {keys}")
    parser.add_argument("--sensors", default=None, help="YAML of sensor noise specs (pipeline/sensors.py)")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="filter runs in parallel processes (default: 2)")
    parser.add_argument("--spawn", action="store_true", help="open the Rerun viewer on the recording at the end")


def add_arguments(parser):
    parser.add_argument("--telemetry", required=True, help="telemetry CSV or Parquet (docs/telemetry.md)")
    parser.add_argument("--columns", default=None, help="column map YAML for another logger's file")
    parser.add_argument("--video", default=None, help="cockpit video (MP4); without it, telemetry (and --fixes) only")
    parser.add_argument("--camera", default=None,
                        help="camera calibration YAML/JSON (default: the video's sidecar, else the default lens)")
    parser.add_argument("--fixes", default=None,
                        help="camera fixes CSV/Parquet (passages timed by hand or by a timing system)")
    parser.add_argument("--gates", default=str(default_track_path()), help="gates.yaml (default: embedded track)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--video-offset", type=parse_offset, default=None, metavar="S|auto",
                        help="t_telemetry = t_pts - offset [s], or 'auto': estimated from the video's rotation "
                             "against the gyro (default: the clip's sidecar .json, else auto)")
    parser.add_argument("--laps", type=int, default=None,
                        help="laps flown in this log (default: the track's 'laps'), for the vision's association")
    parser.add_argument("--truth", default=None, help="simulated race folder to score the run against its truth")
    add_common(parser)


def parse_offset(text: str):
    """A finite number of seconds, or 'auto'."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds or 'auto': {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def parse_variants(keys):
    if not keys:
        return list(VARIANTS)
    out = []
    for k in keys:
        if k not in VARIANT_BY_KEY:
            raise RacepathError(f"--variants: unknown variant '{k}' (choose from {', '.join(VARIANT_BY_KEY)})")
        out.append(VARIANT_BY_KEY[k])
    return [v for v in VARIANTS if v in out]


def check_jobs(jobs: int) -> int:
    if jobs < 1:
        raise RacepathError(f"--jobs must be >= 1, got {jobs}")
    return jobs


def main(args) -> int:
    from pipeline.io.fixes import empty_fixes, merge_fixes, read_fixes
    from pipeline.io.telemetry import load_telemetry
    from pipeline.stages import job
    from pipeline.stages.record import spawn_viewer
    from pipeline.stages.vision import check_video, run_vision_stage

    timings = {}
    t = time.perf_counter()
    variants = parse_variants(args.variants)
    jobs = check_jobs(args.jobs)
    specs = load_specs(args.sensors)
    track = load_track(args.gates)
    if args.laps is not None:
        if not 1 <= args.laps <= 50:
            raise RacepathError(f"--laps must be between 1 and 50, got {args.laps}")
        track = dataclasses.replace(track, laps=args.laps)
    tel = load_telemetry(args.telemetry, track, columns=args.columns)
    video = Path(args.video) if args.video else None
    if video is None and (args.camera or args.video_offset is not None):
        raise RacepathError("--camera and --video-offset need --video")
    if video is not None:
        check_video(video)
    file_fixes = read_fixes(args.fixes, track, _airspeed(tel)) if args.fixes else None
    truth = runner_truth(args.truth, track) if args.truth else None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise RacepathError(f"--out {out}: exists and is not a folder")
    timings["load"] = time.perf_counter() - t

    notes = [f"telemetry: {args.telemetry}"]
    if video is not None:
        t = time.perf_counter()
        offset, offset_note = resolve_offset(video, args.video_offset, tel, args.camera)
        timings["sync"] = time.perf_counter() - t
        t = time.perf_counter()
        stage(f"vision on {video.name}")
        vision = run_vision_stage(video, track, tel, offset, camera_file=args.camera, announce=stage)
        timings["vision"] = time.perf_counter() - t
        notes += [f"video: {video}", offset_note,
                  f"vision: {len(vision.fixes)} camera fixes, {vision.stats.get('frames_decoded', 0)} frames decoded, "
                  f"{vision.stats.get('frames_failed', 0)} failed"]
    else:
        vision = VisionOutput(fixes=empty_fixes())
        notes.append("no video: telemetry only" + (" and the fixes file" if file_fixes is not None else ""))
    if file_fixes is not None:
        n_video = len(vision.fixes)
        vision = dataclasses.replace(vision, fixes=merge_fixes(vision.fixes, file_fixes))
        notes.append(f"fixes file {args.fixes}: {len(file_fixes)} passages"
                     + (f" (with {n_video} from the video; the file's replace the video's)" if n_video else ""))
    result = job.run_job(out, track, tel, vision, truth=truth, variants=variants, specs=specs, jobs=jobs,
                         timings=timings, notes=notes)
    print_summary(result)
    if args.spawn:
        spawn_viewer(out / "racepath.rrd")
    return 0


def _airspeed(tel):
    """Airspeed at t [m/s] (the speed along the gate normal of a passage without its own speed)."""
    if len(tel.tas) == 0:
        raise RacepathError("a fixes file without speeds needs airspeed (tas) in the telemetry")
    return lambda t: float(np.interp(t, tel.tas.time, tel.tas.values[:, 0]))


def resolve_offset(video: Path, given, tel, camera_file) -> tuple[float, str]:
    """The video offset: given, else the sidecar's, else estimated (pipeline.stages.sync)."""
    from pipeline.io.sidecar import read_sidecar

    if given is not None and given != "auto":
        return float(given), f"video offset: {given:+.3f} s (given)"
    side = read_sidecar(video)
    if given is None and side is not None and side.video_offset is not None:
        return side.video_offset, f"video offset: {side.video_offset:+.3f} s (sidecar {side.path.name})"
    from pipeline.stages.sync import synchronise_video

    sync = synchronise_video(video, tel, camera_file)
    stage(f"video offset {sync.offset:+.4f} s +- {1e3 * sync.sigma:.1f} ms (estimated: {sync.method})")
    return sync.offset, f"video offset: {sync.offset:+.4f} s +- {1e3 * sync.sigma:.1f} ms (estimated: {sync.method})"


def runner_truth(race_dir, track):
    from pipeline.io.race_folder import load_race
    from pipeline.stages.job import truth_from_race

    race = load_race(race_dir)
    if set(race.track.order) != set(track.order):
        raise RacepathError(f"--truth {race_dir}: the race was flown on another track ({race.track.name})")
    return truth_from_race(race)


def print_summary(result) -> None:
    table = result.evaluation.table1
    mean = table[table["lap"] == "all"]
    print(f"wrote {len(result.files)} files to {result.out}")
    print("average accuracy index ê [m] over all passages:")
    for _, r in mean.iterrows():
        print(f"  {r['algorithm']:<16} {r['average']:8.2f}")
    if result.evaluation.truth_summary is not None:
        s = result.evaluation.truth_summary
        print("against the truth: RMSE horizontal [m], 0.99-ellipse coverage, IMM GPS flag precision/recall")
        for _, r in s.iterrows():
            extra = ""
            if r["gps_flag_recall"] == r["gps_flag_recall"]:
                extra = f"  flag P={r['gps_flag_precision']:.2f} R={r['gps_flag_recall']:.2f}"
            print(f"  {r['label']:<16} {r['rmse_horizontal']:8.2f} {100 * r['ellipse099_coverage']:6.1f} %{extra}")
    print("stage timings [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in result.timings.items()))
