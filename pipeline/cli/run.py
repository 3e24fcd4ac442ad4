"""racepath run: vision, the 12 variants of the paper's Table 1, evaluation, Rerun recording and report.

    racepath run --telemetry T --video V --gates gates.yaml --out DIR [--video-offset S]
                 [--variants KEY ...] [--truth RACE_DIR] [--sensors SPECS] [--jobs N] [--spawn]

Every input is loaded and validated before anything is written; outputs are
published atomically into DIR (pipeline.stages.job).
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

from pipeline.errors import RacepathError
from pipeline.io.sensor_specs import load_specs
from pipeline.io.track import default_track_path, load_track
from pipeline.stages.progress import stage
from pipeline.stages.results import VARIANT_BY_KEY, VARIANTS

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
    parser.add_argument("--video", required=True, help="cockpit video (MP4)")
    parser.add_argument("--gates", default=str(default_track_path()), help="gates.yaml (default: embedded track)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--video-offset", type=float, default=None,
                        help="t_telemetry = t_pts - offset [s] (default: the clip's sidecar .json, else 0)")
    parser.add_argument("--camera", default=None,
                        help="camera calibration YAML/JSON (default: the clip's sidecar, else the renderer's lens)")
    parser.add_argument("--laps", type=int, default=None,
                        help="laps flown in this log (default: the track's 'laps'), for the vision's association")
    parser.add_argument("--truth", default=None, help="simulated race folder to score the run against its truth")
    add_common(parser)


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
    from pipeline.io.sidecar import video_offset_for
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
    video = Path(args.video)
    offset = video_offset_for(video, args.video_offset)
    check_video(video)
    truth = runner_truth(args.truth, track) if args.truth else None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise RacepathError(f"--out {out}: exists and is not a folder")
    timings["load"] = time.perf_counter() - t

    t = time.perf_counter()
    stage(f"vision on {video.name}")
    vision = run_vision_stage(video, track, tel, offset, camera_file=args.camera, announce=stage)
    timings["vision"] = time.perf_counter() - t
    result = job.run_job(out, track, tel, vision, truth=truth, variants=variants, specs=specs, jobs=jobs,
                            timings=timings, notes=[f"telemetry: {args.telemetry}", f"video: {video}",
                                                    f"video offset: {offset:+.3f} s",
                                                    f"vision: {len(vision.fixes)} camera fixes, "
                                                    f"{vision.stats.get('frames_decoded', 0)} frames decoded, "
                                                    f"{vision.stats.get('frames_failed', 0)} failed"])
    print_summary(result)
    if args.spawn:
        spawn_viewer(out / "racepath.rrd")
    return 0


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
