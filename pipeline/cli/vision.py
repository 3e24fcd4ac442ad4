"""racepath vision: gate passages and camera fixes from a cockpit video.

    racepath vision --video clip.mp4 --gates gates.yaml [--telemetry T] [--video-offset S] --out DIR

Writes ``DIR/fixes.csv`` and ``DIR/fixes.parquet`` (contract: docs/architecture.md, "Camera
fixes"), ``DIR/bearings.csv`` (per-frame pylon bearings, "Pylon bearings") and
``DIR/vision.json`` (decode counts, candidates, messages).  A video that cannot be
read gives one clear error and an empty set of fixes, never invented ones.
"""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.cli.args import finite_float
from pipeline.errors import RacepathError
from pipeline.io.atomic import check_output_folder, write_text
from pipeline.io.fixes import empty_fixes, write_fixes
from pipeline.io.sidecar import offset_source, video_offset_for
from pipeline.io.track import default_track_path, load_track

HELP = "Detect pylons in a cockpit video, time each gate passage and write camera fixes."


def add_arguments(parser):
    parser.add_argument("--video", required=True, help="cockpit video (mp4/mkv/...; PTS define time)")
    parser.add_argument("--gates", default=str(default_track_path()), help="gates.yaml (default: embedded track)")
    parser.add_argument("--telemetry", help="telemetry CSV/Parquet: AHRS attitude and GPS help detection/association")
    parser.add_argument("--columns", help="column map YAML for a telemetry file of another logger")
    parser.add_argument(
        "--video-offset", type=finite_float, default=None,
        help="t_telemetry = t_pts - offset [s] (default: the clip sidecar's video_offset, else 0)",
    )
    parser.add_argument("--camera", help="camera calibration YAML/JSON (default: the sidecar's, else the renderer's)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument(
        "--detector", choices=("colour", "generic"), default="colour",
        help="without telemetry: 'colour' (the gate colours' windows, default) or 'generic' (paint-free thin "
             "tapered objects, roll and pitch from the horizon; finds more gates right but times passages worse: "
             "docs/vision.md)",
    )


def _write(out: Path, fixes, report: dict, bearings=None) -> None:
    """The outputs as one set: signals are held over the writes (an interrupt cannot mix two runs)."""
    from pipeline.io.bearings import empty_bearings, write_bearings
    from pipeline.stages.interrupt import signals_held

    text = json.dumps(report, indent=2, allow_nan=False) + "\n"
    with signals_held():
        write_fixes(out, fixes)
        write_bearings(out, empty_bearings() if bearings is None else bearings)
        write_text(out / "vision.json", text)


def main(args) -> int:
    from pipeline.stages.vision import VideoUnreadable, check_overlap, run_vision_stage

    video = Path(args.video)
    if args.columns and not args.telemetry:
        raise RacepathError("--columns needs --telemetry: it maps the columns of that log")
    out = check_output_folder(args.out)
    track = load_track(args.gates)
    tel = None
    if args.telemetry:
        from pipeline.io.telemetry import load_telemetry

        tel = load_telemetry(args.telemetry, track, args.columns)
    offset = video_offset_for(video, args.video_offset) if video.is_file() else (args.video_offset or 0.0)
    source = offset_source(video, args.video_offset) if video.is_file() else "--video-offset"
    report = {"video": str(video), "gates": str(args.gates), "telemetry": args.telemetry, "video_offset": offset,
              "video_offset_source": source, "detector": args.detector}
    notes = [check_overlap(video, tel, offset)] if tel is not None and video.is_file() else []
    print(f"vision: video offset {offset:+.3f} s ({source})")
    try:
        result = run_vision_stage(video, track, tel, offset, args.camera, generic=args.detector == "generic")
    except VideoUnreadable as exc:
        report.update(status="error", message=str(exc), fixes=0)
        _write(out, empty_fixes(), report)
        raise RacepathError(f"{exc}; wrote an empty set of fixes to {out}") from None
    s = result.stats
    report.update(
        status="ok", fixes=len(result.fixes), candidates=s["candidates"],
        frames_decoded=s["frames_decoded"], frames_failed=s["frames_failed"], frames_expected=s["frames_expected"],
        frames_with_pylons=s["frames_with_pylons"], decode_errors=s["decode_errors"],
        messages=[n for n in notes if n] + result.messages,
    )  # fmt: skip
    report["bearings"] = s.get("bearings", 0)
    _write(out, result.fixes, report, result.bearings)
    print(f"vision: {s['frames_decoded']} frames decoded, {s['frames_failed']} failed; "
          f"{s['candidates']} passages, {len(result.fixes)} fixes -> {out}")
    for f in result.fixes.itertuples():
        print(f"  lap {f.lap} {f.gate_id:>4}  t {f.time:10.4f} s  +- {1e3 * f.sigma_time:5.1f} ms  "
              f"lateral {f.lateral_offset:+5.2f} m  frames {f.frame_first}-{f.frame_last}")
    for m in report["messages"]:
        print(f"vision: {m}")
    return 0
