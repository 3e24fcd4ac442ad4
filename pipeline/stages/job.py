"""The end-to-end job shared by ``racepath run`` and ``racepath demo``, as a readable stage list.

    vision -> estimate (each variant) -> evaluate -> record -> report

Inputs are loaded and validated by the caller before anything is written.  Every
output goes to a staging folder inside ``out`` first and is moved onto its final
name (one ``os.replace`` per file) only when all stages succeeded: a failure or an
interruption (SIGINT, SIGTERM: ``pipeline.stages.interrupt``) leaves the previous
result set untouched and no partial file behind.  A run replaces the whole previous
result set: ``manifest.txt`` lists the files of the set, and the previous set's
files the new one lacks are removed when it is published (signals held meanwhile).

Run folder (docs/architecture.md): ``racepath.rrd``, ``table1.csv``, ``table1.md``,
``accuracy.csv``, ``truth_errors.csv``, ``truth_summary.csv`` (simulated races),
``report.md``, ``*.png``, ``fixes.csv``, ``estimates/<variant>.parquet``, the pilot's sheet
(``pilot_sheet.md``, ``pilot_map.png``, ``pilot_passages.csv``), map exports (``path.geojson``,
``path.kml``, ``path.gpx``, ``path.csv``) and ``manifest.txt``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import RacepathError
from pipeline.io.atomic import write_text
from pipeline.io.bearings import write_bearings
from pipeline.io.estimates import write_estimate
from pipeline.io.fixes import write_fixes
from pipeline.io.sensor_specs import SensorSpecs
from pipeline.stages import estimate as estimate_stage
from pipeline.stages import evaluate as evaluate_stage
from pipeline.stages import report as report_stage
from pipeline.stages.interrupt import signals_held
from pipeline.stages.pilot_sheet import write_pilot_sheet
from pipeline.stages.progress import Progress, stage
from pipeline.stages.record import Recorder
from pipeline.stages.results import VARIANTS, Estimate, Variant, VisionOutput

MANIFEST = "manifest.txt"  # the result set of the run, one relative path a line


@dataclass
class Truth:
    """Simulated truth for scoring: path, true passages, GPS stamps and unreliable windows."""

    time: np.ndarray  # (n,)
    ned: np.ndarray  # (n, 3)
    passages: pd.DataFrame  # lap, gate_id, time, north, east, down
    gps_time: np.ndarray
    windows: list[tuple[float, float]]
    wind: np.ndarray | None = None  # (n, 2) true horizontal wind [m/s, NED velocity of the air] on ``time``


def truth_from_race(race) -> Truth:
    """Truth of a simulated race folder (pipeline.race.Race or pipeline.simulate.SimulatedRace)."""
    tr = race.truth
    tel = race.telemetry
    gps_time = tel.loc[np.isfinite(tel["gps_lat"]) & np.isfinite(tel["gps_lon"]), "time"].to_numpy(float)
    windows = [(float(w["start"]), float(w["end"])) for w in
               race.unreliable_gps]
    passages = race.passages.copy()
    passages["gate_id"] = passages["gate_id"].astype(str)
    wind = tr[["wind_n", "wind_e"]].to_numpy(float) if {"wind_n", "wind_e"} <= set(tr.columns) else None
    return Truth(time=tr["time"].to_numpy(float), ned=tr[["x_E", "y_E", "z_E"]].to_numpy(float),
                 passages=passages, gps_time=gps_time, windows=windows, wind=wind)


@dataclass
class RunResult:
    out: Path
    estimates: dict[str, Estimate]
    evaluation: evaluate_stage.Evaluation
    timings: dict[str, float]
    files: list[Path]
    rrd_rows: dict[str, int]


def gps_flags(estimates: dict[str, Estimate], gps_time: np.ndarray) -> np.ndarray | None:
    """IMM's unreliable-GPS flag at the GPS stamps: P(model 2) > 0.5 of Filter 3 + G (else Filter 3)."""
    for key in ("filter3_g", "filter3"):
        est = estimates.get(key)
        if est is not None and est.model_prob is not None:
            return np.interp(gps_time, est.time, est.model_prob[:, 1]) > evaluate_stage.UNRELIABLE_THRESHOLD
    return None


BEARING_POSE = ("smoother3_bg", "smoother3_b", "filter3_bg", "filter3_b")  # the camera pose the rays start at


def bearing_rays(table: pd.DataFrame, estimates: dict[str, Estimate]):
    """(frame, starts, ends, labels) of the bearing rays: from the camera centre of the first estimate of
    :data:`BEARING_POSE` present (else the exported one) along each measured body ray, turned to NED by that
    estimate's attitude, as far as the pylon end (base and top: two rays a row)."""
    from estimation import attitude, model
    from pipeline.stages.flight_path import best_variant

    est = next((estimates[k] for k in BEARING_POSE if k in estimates), None) or best_variant(estimates)
    t = table["time"].to_numpy(float)
    pos = est.position_at(t)
    q = np.stack([np.interp(t, est.time, est.x[:, i]) for i in range(3, 7)], axis=1)
    R = model.rotation_body_to_ned(attitude.unit(q))
    start = pos + np.einsum("nij,nj->ni", R, table[["lever_x", "lever_y", "lever_z"]].to_numpy(float))
    frames, starts, ends, labels = [], [], [], []
    for end, cols in ((["north", "east", "base_down"], ["base_x", "base_y", "base_z"]),
                      (["top_north", "top_east", "top_down"], ["top_x", "top_y", "top_z"])):
        target = table[end].to_numpy(float)
        ray = np.einsum("nij,nj->ni", R, table[cols].to_numpy(float))
        reach = np.linalg.norm(target - start, axis=1)
        frames.append(table["frame"].to_numpy(int))
        starts.append(start)
        ends.append(start + ray * reach[:, None])
        labels += [f"{g} {'LR'[p]} lap {lap}" for g, p, lap in zip(table["gate_id"], table["pylon"], table["lap"],
                                                                    strict=True)]
    frame = np.concatenate(frames)
    order = np.argsort(frame, kind="stable")
    return frame[order], np.concatenate(starts)[order], np.concatenate(ends)[order], [labels[i] for i in order]


def record_run(path: Path, run_id: str, track, tel, vision: VisionOutput, estimates: dict[str, Estimate],
               truth: Truth | None, pilot_sheet: str | None = None) -> Recorder:
    """Log every stage of the run to one .rrd."""
    with Recorder(path, run_id=run_id, origin=track.origin) as rec:
        rec.log_track(track)
        rec.log_telemetry(tel)
        down = -np.interp(tel.gps.time, tel.baro.time, tel.baro.values[:, 0])
        rec.log_gps(tel.gps, down, gps_flags(estimates, tel.gps.time))
        fx = vision.fixes
        if len(fx):
            fix_down = -np.interp(fx["time"], tel.baro.time, tel.baro.values[:, 0])
            ned = np.column_stack([fx["north"], fx["east"], fix_down])
            labels = [f"{g} lap {lap}" for g, lap in zip(fx["gate_id"], fx["lap"], strict=True)]
            rec.log_fixes(fx["time"].to_numpy(float), ned, labels)
            rec.log_passages(fx["time"].to_numpy(float),
                             [f"{g} lap {lap} at t = {t:.3f} s" for g, lap, t in
                              zip(fx["gate_id"], fx["lap"], fx["time"], strict=True)])
        if truth is not None:
            p = truth.passages
            rec.log_truth(truth.time, truth.ned, p["time"].to_numpy(float),
                          p[["north", "east", "down"]].to_numpy(float),
                          [f"{g} lap {lap}" for g, lap in zip(p["gate_id"], p["lap"], strict=True)],
                          wind=truth.wind)
        if pilot_sheet is not None:
            rec.log_document("report/pilot_sheet", pilot_sheet)
        if vision.bearings is not None and len(vision.bearings) and vision.frame_times is not None:
            rec.log_bearings(vision.frame_times, *bearing_rays(vision.bearings, estimates))
        for est in estimates.values():
            if truth is not None:
                rec.log_estimate(est, truth.time[::5], truth.ned[::5])
            else:
                rec.log_estimate(est)
        if vision.video is not None:
            rec.log_video(vision.video)
            if vision.detections is not None and vision.frame_times is not None:
                rec.log_detections(vision.detections, vision.frame_times)
                if vision.regions is not None and vision.rejected is not None:
                    rec.log_guide(vision.regions, vision.rejected, vision.frame_times)
    return rec


def run_job(out: str | Path, track, tel, vision: VisionOutput, *, truth: Truth | None = None,
            variants: Sequence[Variant] = VARIANTS, specs: SensorSpecs | None = None, jobs: int = 1,
            timings: dict[str, float] | None = None, notes: Sequence[str] = (),
            export_variant: str | None = None, record: bool = True, profile: str = "robust") -> RunResult:
    """Estimate, evaluate, record and report into ``out`` (see the module docstring).

    ``profile``: the estimation profile (:func:`pipeline.stages.estimate.profile_config`), or "both":
    the robust profile's outputs plus the paper profile's tables (``table1_paper.csv`` ...).
    """
    if profile not in (*estimate_stage.PROFILES, "both"):
        raise RacepathError(f"unknown profile '{profile}' (choose from {', '.join(estimate_stage.PROFILES)}, both)")
    main_profile = "robust" if profile == "both" else profile
    extra_profiles = ["paper"] if profile == "both" else []
    out = Path(out)
    timings = dict(timings or {})
    specs = specs or SensorSpecs()
    notes = list(notes)
    variants = list(variants)
    if not len(vision.fixes) and any(v.camera for v in variants):
        kept = [v for v in variants if not v.camera]
        if not kept:
            raise RacepathError("the vision stage found no gate passage, so no '+ G' variant can run")
        notes.append("the vision stage found no gate passage: the '+ G' variants were skipped")
        stage("no camera fixes: skipping the '+ G' variants")
        variants = kept
    if (vision.bearings is None or not len(vision.bearings)) and any(v.bearings for v in variants):
        kept = [v for v in variants if not v.bearings]
        if not kept:
            raise RacepathError("no pylon bearings were measured, so no '+ B' variant can run")
        if vision.bearings is not None:  # a video was processed: say so (without one, '+ B' is not expected)
            notes.append("the vision stage measured no pylon bearing: the '+ B' variants were skipped")
            stage("no pylon bearings: skipping the '+ B' variants")
        variants = kept
    out.mkdir(parents=True, exist_ok=True)
    with signals_held():  # a signal between creating the folder and the try below would leave it behind
        staging = Path(tempfile.mkdtemp(prefix=".racepath-staging-", dir=out))
    try:
        t = time.perf_counter()
        estimates = _estimate(tel, vision, specs, main_profile, variants, jobs)
        extra = {name: _estimate(tel, vision, specs, name, variants, jobs) for name in extra_profiles}
        timings["estimate"] = time.perf_counter() - t

        t = time.perf_counter()
        passages = vision.fixes[["lap", "gate_id", "time"]] if len(vision.fixes) else pd.DataFrame(
            {"lap": pd.Series(dtype=int), "gate_id": pd.Series(dtype=str), "time": pd.Series(dtype=float)})
        evaluation = evaluate_stage.evaluate(estimates, track, passages, truth)
        extra_eval = {name: evaluate_stage.evaluate(est, track, passages, truth) for name, est in extra.items()}
        timings["evaluate"] = time.perf_counter() - t

        t = time.perf_counter()
        stage("recording racepath.rrd")
        sheet_variant = write_pilot_sheet(staging, estimates, track, tel, export_variant)
        notes.append(f"pilot's sheet (pilot_sheet.md), map exports (path.geojson/.kml/.gpx/.csv): {sheet_variant}")
        rec = record_run(staging / "racepath.rrd", out.resolve().name, track, tel, vision, estimates, truth,
                         pilot_sheet=(staging / "pilot_sheet.md").read_text()) if record else None
        timings["record"] = time.perf_counter() - t

        t = time.perf_counter()
        stage("writing tables, plots and report")
        (staging / "estimates").mkdir()
        for est in estimates.values():
            write_estimate(staging / "estimates", est)
        if len(vision.fixes):
            write_fixes(staging, vision.fixes)
        if vision.bearings is not None and len(vision.bearings):
            write_bearings(staging, vision.bearings)
        report_stage.write_tables(staging, evaluation, track)
        for name, ev in extra_eval.items():
            report_stage.write_tables(staging, ev, track, suffix=f"_{name}")
        timings["report"] = time.perf_counter() - t
        report_stage.write_report(staging, evaluation, estimates, track, passages, truth, notes=notes,
                                  timings=timings, profile=main_profile, extra_tables=extra_eval)
        files = _publish(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return RunResult(out=out, estimates=estimates, evaluation=evaluation, timings=timings, files=files,
                     rrd_rows=dict(rec.rows) if rec is not None else {})


def _estimate(tel, vision: VisionOutput, specs: SensorSpecs, profile: str, variants, jobs: int):
    from pipeline.stages import segments

    pieces = [p for p in segments.segments(tel) if p[1] - p[0] >= segments.MIN_SEGMENT]
    n_tasks = len({(v.filter, v.camera, v.bearings) for v in variants})
    stage(f"estimating {len(variants)} variants, {profile} profile ({n_tasks} filter runs with their smoothers, "
          f"{jobs} jobs)")
    with Progress(f"filtering ({profile})", n_tasks * max(len(pieces), 1)) as bar:
        return segments.estimate_pieces(tel, vision.fixes, specs, profile, variants, jobs=jobs,
                                        bearings=vision.bearings, bearings_white=vision.bearings_white,
                                        progress=lambda name: bar.update(note=name))


def previous_results(out: Path) -> list[str]:
    """The result set of the last run published into ``out`` (its manifest), as relative paths."""
    path = out / MANIFEST
    if not path.is_file():
        return []
    names = [line.strip() for line in path.read_text(errors="replace").splitlines() if line.strip()]
    return [n for n in names if not Path(n).is_absolute() and ".." not in Path(n).parts]


def _publish(staging: Path, out: Path) -> list[Path]:
    """Replace the previous result set of ``out`` by the staged one: every staged file renamed onto its name,
    then the files of the previous set the new one lacks removed, the manifest last.  Signals are held
    meanwhile (renames only: milliseconds), so an interrupted run leaves the old set or the new one."""
    names = sorted(p.relative_to(staging).as_posix() for p in staging.rglob("*") if p.is_file())
    write_text(staging / MANIFEST, "".join(f"{n}\n" for n in names))
    with signals_held():
        stale = set(previous_results(out)) - set(names) - {MANIFEST}
        for name in names:
            dst = out / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(staging / name, dst)
        for name in sorted(stale):
            if (out / name).is_file() or (out / name).is_symlink():
                (out / name).unlink()
            parent = (out / name).parent
            if parent != out and parent.is_dir() and not any(parent.iterdir()):
                parent.rmdir()  # a folder the old set alone used
        os.replace(staging / MANIFEST, out / MANIFEST)
    return [out / n for n in names] + [out / MANIFEST]
