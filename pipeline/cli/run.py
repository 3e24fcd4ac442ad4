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

import os
from pathlib import Path

from pipeline.cli.args import finite_float
from pipeline.errors import RacepathError
from pipeline.io.track import MAX_LAPS, default_track_path
from pipeline.stages.results import VARIANTS

HELP = ("Reconstruct the flight path from telemetry + cockpit video: the 12 variants of Table 1, Smoother 4 and "
        "the pylon-bearing variants, "
        ".rrd and report.")


def add_common(parser) -> None:
    """Options shared with ``racepath demo``."""
    keys = ", ".join(v.key for v in VARIANTS)
    parser.add_argument("--variants", nargs="+", metavar="KEY", default=None,
                        help=f"variants to run (default: all {len(VARIANTS)}; the '+ B' ones need a video): {keys}")
    parser.add_argument("--sensors", default=None, help="YAML of sensor noise specs (pipeline/io/sensor_specs.py)")
    parser.add_argument("--profile", choices=["robust", "paper", "both"], default="robust",
                        help="estimation profile: robust (default: innovation gate, jamming budget), paper (the "
                             "paper's filters exactly), both (robust outputs + the paper's Table 1 as table1_paper)")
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
    return finite_float(text)


def parse_variants(keys):
    """--variants keys -> Variants in Table 1 order (RacepathError naming the option)."""
    from pipeline.stages.flight import select_variants

    try:
        return select_variants(keys)
    except RacepathError as exc:
        raise RacepathError(f"--variants: {exc}") from None


def check_jobs(jobs: int) -> int:
    if jobs < 1:
        raise RacepathError(f"--jobs must be >= 1, got {jobs}")
    return jobs


def main(args) -> int:
    from pipeline.stages.flight import Flight, run_flight
    from pipeline.stages.record import spawn_viewer

    parse_variants(args.variants)
    check_jobs(args.jobs)
    if args.laps is not None and not 1 <= args.laps <= MAX_LAPS:
        raise RacepathError(f"--laps must be between 1 and {MAX_LAPS}, got {args.laps}")
    flight = Flight(telemetry=args.telemetry, out=args.out, gates=args.gates, columns=args.columns,
                    video=args.video, camera=args.camera, video_offset=args.video_offset, fixes=args.fixes,
                    laps=args.laps, truth=args.truth, variants=args.variants, sensors=args.sensors, jobs=args.jobs,
                    profile=args.profile)
    if args.video is None and (args.camera or args.video_offset is not None):
        raise RacepathError("--camera and --video-offset need --video")
    result = run_flight(flight)
    print_summary(result)
    if args.spawn:
        spawn_viewer(Path(args.out) / "racepath.rrd")
    return 0


def print_summary(result) -> None:
    table = result.evaluation.table1
    mean = table[table["lap"] == "all"]
    print(f"wrote {len(result.files)} files to {result.out}")
    if mean.empty:  # telemetry only, or no passage found: Table 1 needs passages
        print("average accuracy index ê: no gate passage to evaluate it at (no camera fixes)")
    else:
        print("average accuracy index ê [m] over all passages:")
        w = max(len(str(a)) for a in mean["algorithm"])
        for _, r in mean.iterrows():
            print(f"  {r['algorithm']:<{w}} {r['average']:8.2f}")
    if result.evaluation.truth_summary is not None:
        s = result.evaluation.truth_summary
        print("against the truth: RMSE horizontal [m], 0.99-ellipse coverage, IMM GPS flag precision/recall")
        w = max(len(str(a)) for a in s["label"])
        for _, r in s.iterrows():
            extra = ""
            if r["gps_flag_recall"] == r["gps_flag_recall"]:
                extra = f"  flag P={r['gps_flag_precision']:.2f} R={r['gps_flag_recall']:.2f}"
            print(f"  {r['label']:<{w}} {r['rmse_horizontal']:8.2f} {100 * r['ellipse099_coverage']:6.1f} %{extra}")
    print("stage timings [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in result.timings.items()))
