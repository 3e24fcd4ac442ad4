"""racepath vision: gate passages and camera fixes from a cockpit video.

    racepath vision --video clip.mp4 --gates gates.yaml [--telemetry T] [--video-offset S] --out DIR

Writes ``DIR/fixes.csv`` and ``DIR/fixes.parquet`` (contract: docs/architecture.md, "Camera
fixes") and ``DIR/vision.json`` (decode counts, candidates, messages).  A video that cannot be
read gives one clear error and an empty set of fixes, never invented ones.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import RacepathError
from pipeline.io.atomic import write_table, write_text
from pipeline.io.camera_file import camera_for_video
from pipeline.io.track import Track, default_track_path, load_track

HELP = "Detect pylons in a cockpit video, time each gate passage and write camera fixes."

FIX_COLUMNS = {
    "time": "float64", "gate_id": "object", "lap": "int64", "north": "float64", "east": "float64",
    "cov_nn": "float64", "cov_ne": "float64", "cov_ee": "float64", "frame_first": "int64",
    "frame_last": "int64", "confidence": "float64", "lateral_offset": "float64", "sigma_time": "float64",
    "speed": "float64",
}  # fmt: skip


def add_arguments(parser):
    parser.add_argument("--video", required=True, help="cockpit video (mp4/mkv/...; PTS define time)")
    parser.add_argument("--gates", default=str(default_track_path()), help="gates.yaml (default: embedded track)")
    parser.add_argument("--telemetry", help="telemetry CSV/Parquet: AHRS attitude and GPS help detection/association")
    parser.add_argument("--columns", help="column map YAML for a telemetry file of another logger")
    parser.add_argument(
        "--video-offset", type=float, default=None,
        help="t_telemetry = t_pts - offset [s] (default: the clip sidecar's video_offset, else 0)",
    )
    parser.add_argument("--camera", help="camera calibration YAML/JSON (default: the sidecar's, else the renderer's)")
    parser.add_argument("--out", required=True, help="output folder")


def course_of_track(track: Track):
    """pipeline Track -> vision Course (plain arrays; vision never imports pipeline)."""
    from vision.course import Course, make_gate

    gates = {
        gid: make_gate(gid, g.colour, g.pylons[:, :2], g.height, track.normal(gid), g.maneuver_after)
        for gid, g in track.gates.items()
    }
    return Course(gates, tuple(track.sequence()))


def telemetry_inputs(tel):
    """pipeline Telemetry -> vision Attitude (AHRS) and Positions (GPS north/east)."""
    from vision.stage import Attitude, Positions

    a = tel.ahrs
    attitude = Attitude(a.time, a.column("roll"), a.column("pitch"), a.column("yaw")) if len(a) > 1 else None
    g = tel.gps
    gps = Positions(g.time, g.values[:, 0], g.values[:, 1]) if len(g) > 0 else None
    return attitude, gps


def _sidecar(video: Path) -> dict:
    side = video.with_suffix(".json")
    if not side.is_file():
        return {}
    try:
        data = json.loads(side.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RacepathError(f"{side}: clip sidecar is not valid JSON: {exc}") from None
    return data if isinstance(data, dict) else {}


def fixes_frame(fixes) -> pd.DataFrame:
    """Camera fixes as the contract's table (an empty table keeps its columns and types)."""
    rows = [
        {
            "time": f.time, "gate_id": f.gate_id, "lap": f.lap, "north": f.north, "east": f.east,
            "cov_nn": f.cov[0, 0], "cov_ne": f.cov[0, 1], "cov_ee": f.cov[1, 1], "frame_first": f.frame_first,
            "frame_last": f.frame_last, "confidence": f.confidence, "lateral_offset": f.lateral_offset,
            "sigma_time": f.sigma_time, "speed": f.speed,
        }
        for f in fixes
    ]  # fmt: skip
    frame = pd.DataFrame(rows, columns=list(FIX_COLUMNS))
    return frame.astype(FIX_COLUMNS)


def _write(out: Path, fixes, report: dict) -> None:
    frame = fixes_frame(fixes)
    numeric = frame.select_dtypes("number").to_numpy(dtype=float)
    if not np.all(np.isfinite(numeric)):
        raise RacepathError("internal: a fix has a non-finite value; nothing written")
    write_table(out / "fixes.csv", frame)
    write_table(out / "fixes.parquet", frame)
    write_text(out / "vision.json", json.dumps(report, indent=2) + "\n")


def main(args) -> int:
    from vision.decode import VideoError
    from vision.stage import run_vision

    video = Path(args.video)
    out = Path(args.out)
    track = load_track(args.gates)
    course = course_of_track(track)
    attitude = gps = None
    if args.telemetry:
        from pipeline.io.telemetry import load_telemetry

        attitude, gps = telemetry_inputs(load_telemetry(args.telemetry, track, args.columns))
    sidecar = _sidecar(video) if video.is_file() else {}
    offset = args.video_offset if args.video_offset is not None else float(sidecar.get("video_offset", 0.0))
    report = {"video": str(video), "gates": str(args.gates), "telemetry": args.telemetry, "video_offset": offset}
    try:
        camera = camera_for_video(video, args.camera)
        result = run_vision(video, course, camera, offset, attitude, gps)
    except VideoError as exc:
        report.update(status="error", message=str(exc), fixes=0)
        _write(out, [], report)
        raise RacepathError(f"{exc}; wrote an empty set of fixes to {out}") from None
    s = result.stats
    report.update(
        status="ok", fixes=len(result.fixes), candidates=len(result.candidates),
        frames_decoded=s.frames_decoded, frames_failed=s.frames_failed, frames_expected=s.frames_expected,
        frames_with_pylons=result.frames_with_pylons, decode_errors=s.errors, messages=result.messages,
    )  # fmt: skip
    _write(out, result.fixes, report)
    print(f"vision: {s.frames_decoded} frames decoded, {s.frames_failed} failed; "
          f"{len(result.candidates)} passages, {len(result.fixes)} fixes -> {out}")
    for f in result.fixes:
        print(f"  lap {f.lap} {f.gate_id:>4}  t {f.time:10.4f} s  +- {1e3 * f.sigma_time:5.1f} ms  "
              f"lateral {f.lateral_offset:+5.2f} m  frames {f.frame_first}-{f.frame_last}")
    for m in result.messages:
        print(f"vision: {m}")
    return 0
