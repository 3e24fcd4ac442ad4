"""One flight end to end, as ``racepath run`` and each task of ``racepath batch`` run it.

load and validate every input -> (video offset: given, sidecar or estimated) -> vision ->
fixes file -> the job (estimate, evaluate, record, report, pilot's sheet, exports).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import RacepathError
from pipeline.io.atomic import check_output_folder
from pipeline.io.fixes import empty_fixes, merge_fixes, read_fixes
from pipeline.io.sensor_specs import load_specs
from pipeline.io.telemetry import load_telemetry
from pipeline.io.track import MAX_LAPS, default_track_path, load_track
from pipeline.stages import job
from pipeline.stages.progress import stage
from pipeline.stages.results import VARIANT_BY_KEY, VARIANTS, Variant, VisionOutput
from pipeline.stages.segments import check_duration


@dataclass(frozen=True)
class Flight:
    """The inputs of one flight (paths as given; every field but ``telemetry`` and ``out`` optional)."""

    telemetry: str | Path
    out: str | Path
    gates: str | Path = default_track_path()
    columns: str | Path | None = None
    video: str | Path | None = None
    camera: str | Path | None = None
    video_offset: float | str | None = None  # seconds, "auto", or None (the sidecar's, else auto)
    fixes: str | Path | None = None
    laps: int | None = None
    truth: str | Path | None = None  # a simulated race folder to score against
    variants: Sequence[str] | None = None
    sensors: str | Path | None = None
    jobs: int = 1
    profile: str = "robust"  # estimation profile (pipeline.stages.estimate.PROFILES, or "both")


def select_variants(keys: Sequence[str] | None) -> list[Variant]:
    if not keys:
        return list(VARIANTS)
    unknown = [k for k in keys if k not in VARIANT_BY_KEY]
    if unknown:
        raise RacepathError(f"unknown variant(s) {', '.join(unknown)} (choose from {', '.join(VARIANT_BY_KEY)})")
    return [v for v in VARIANTS if v.key in keys]


def airspeed(tel):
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


def truth_of(race_dir, track) -> job.Truth:
    from pipeline.io.race_folder import load_race

    race = load_race(race_dir)
    if set(race.track.order) != set(track.order):
        raise RacepathError(f"truth {race_dir}: the race was flown on another track ({race.track.name})")
    return job.truth_from_race(race)


def run_flight(f: Flight, record: bool = True) -> job.RunResult:
    """Every input loaded and checked before anything is written, then the run (module docstring)."""
    from pipeline.stages.vision import check_overlap, check_video, run_vision_stage

    timings = {}
    t = time.perf_counter()
    variants = select_variants(f.variants)
    if f.jobs < 1:
        raise RacepathError(f"jobs must be >= 1, got {f.jobs}")
    out = check_output_folder(f.out)
    specs = load_specs(f.sensors)
    track = load_track(f.gates)
    if f.laps is not None:
        if not 1 <= f.laps <= MAX_LAPS:
            raise RacepathError(f"laps must be between 1 and {MAX_LAPS}, got {f.laps}")
        track = dataclasses.replace(track, laps=f.laps)
    tel = load_telemetry(f.telemetry, track, columns=f.columns)
    video = Path(f.video) if f.video else None
    if video is None and (f.camera or f.video_offset is not None):
        raise RacepathError("a camera and a video offset need a video")
    if video is not None:
        from pipeline.stages.estimate import require_attitude

        require_attitude(tel)  # before the vision's minutes
        check_video(video)
    check_duration(tel)  # before the vision's minutes
    file_fixes = read_fixes(f.fixes, track, airspeed(tel), span=(tel.start, tel.end)) if f.fixes else None
    truth = truth_of(f.truth, track) if f.truth else None
    timings["load"] = time.perf_counter() - t

    notes = [f"telemetry: {f.telemetry}"]
    if video is not None:
        t = time.perf_counter()
        offset, offset_note = resolve_offset(video, f.video_offset, tel, f.camera)
        timings["sync"] = time.perf_counter() - t
        overlap_note = check_overlap(video, tel, offset)
        if overlap_note:
            stage(f"vision: {overlap_note}")
            notes.append(overlap_note)
        t = time.perf_counter()
        stage(f"vision on {video.name}")
        vision = run_vision_stage(video, track, tel, offset, camera_file=f.camera, announce=stage)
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
        notes.append(f"fixes file {f.fixes}: {len(file_fixes)} passages"
                     + (f" (with {n_video} from the video; the file's replace the video's)" if n_video else ""))
    return job.run_job(out, track, tel, vision, truth=truth, variants=variants, specs=specs, jobs=f.jobs,
                       timings=timings, notes=notes, record=record, profile=f.profile)
