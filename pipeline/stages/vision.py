"""The vision stage: video -> detections, passages and camera fixes, for every command.

A thin adapter over the ``vision`` package (which never imports pipeline): the Track
becomes a ``vision.course.Course``, the telemetry (optional) gives the attitude and
position priors, and the result comes back as a :class:`pipeline.stages.results.VisionOutput`.
``racepath vision``, ``racepath run`` and ``racepath demo`` all call :func:`run_vision_stage`.
"""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np

from pipeline.errors import RacepathError
from pipeline.io.camera_file import camera_for_video
from pipeline.io.fixes import fixes_frame
from pipeline.io.track import Track
from pipeline.stages.bearings import bearings_frame
from pipeline.stages.progress import Progress
from pipeline.stages.results import Detections, VideoInfo, VisionOutput
from vision.course import Course, make_gate
from vision.decode import VideoError, probe
from vision.guide import PosePrior, trusted_mask
from vision.params import GuideParams
from vision.stage import Attitude, Positions, VisionParams, run_vision

# The vision stage takes the AHRS attitude as a prior (pylons near-vertical after removing the roll) and
# GPS north/east as association hints.  Measured on the demo race (seed 1, 2 laps, 640x360) with the
# current vision/: with the attitude 18 of 18 passages, timing within 2 ms of the truth; without it 16 of 18
# (RMS 24 ms, colour order only; the switch stays for such comparisons).
USE_ATTITUDE = True


class VideoUnreadable(RacepathError):
    """The video file cannot be decoded (the vision command still writes an empty set of fixes)."""


def check_video(path: Path) -> None:
    """Fail early, with one line, on a missing file or a file that is not a video."""
    path = Path(path)
    if not path.is_file():
        raise RacepathError(f"{path}: no such video file")
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise RacepathError(f"{path}: the file has no video stream")
            stream = container.streams.video[0]
            for _ in container.decode(stream):
                return
    except av.error.FFmpegError as exc:
        raise RacepathError(f"{path}: not a readable video ({type(exc).__name__}: {exc})") from None
    raise RacepathError(f"{path}: the video has no decodable frame")


def video_span(path: Path) -> tuple[float, float]:
    """First and last presentation time of the video stream [s] from the container, without decoding."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        base = stream.time_base
        start = float(stream.start_time * base) if stream.start_time is not None else 0.0
        if stream.duration:
            length = float(stream.duration * base)
        elif container.duration:
            length = container.duration / av.time_base
        else:
            length = stream.frames / float(stream.average_rate) if stream.frames and stream.average_rate else 0.0
    return start, start + length


def check_overlap(video: Path, tel, video_offset: float) -> str | None:
    """The video's span on the telemetry clock (t = t_pts - video_offset) against the telemetry's.

    No overlap raises RacepathError naming both spans (a wrong offset, or the wrong log); a partial
    overlap returns a note for the report, full overlap None (also for an unreadable video: the vision
    stage reports that)."""
    try:
        span = video_span(video)
    except (av.error.FFmpegError, IndexError, OSError):
        return None
    t0, t1 = (t - video_offset for t in span)
    lo, hi = max(t0, tel.start), min(t1, tel.end)
    if hi <= lo:
        raise RacepathError(
            f"{video}: the video spans telemetry time {t0:.2f} to {t1:.2f} s (video offset {video_offset:+.3f} s) "
            f"but {tel.source} covers {tel.start:.2f} to {tel.end:.2f} s: they do not overlap "
            f"(check --video-offset or the clip's sidecar)"
        )
    if hi - lo < (t1 - t0) - 1e-6:
        return (f"only {hi - lo:.1f} s of the video's {t1 - t0:.1f} s overlap the telemetry "
                f"({lo:.2f} to {hi:.2f} s): passages outside cannot be used")
    return None


def within_telemetry(fixes, bearings, start: float, end: float):
    """The fixes and bearings stamped within the telemetry [start, end], and a note naming the passages left
    out (None when none is): a passage the log does not cover has no estimate to fix (a video that overlaps
    the log in part; docs/architecture.md, "Fixes file")."""
    inside = fixes["time"].between(start, end)
    note = None
    if not inside.all():
        out = ", ".join(f"{g} at {t:.2f} s" for g, t in zip(fixes["gate_id"][~inside], fixes["time"][~inside],
                                                           strict=True))
        note = f"{int((~inside).sum())} passage(s) outside the telemetry ({start:.2f} to {end:.2f} s) left out: {out}"
    keep = bearings["time"].between(start, end)
    return fixes[inside].reset_index(drop=True), bearings[keep].reset_index(drop=True), note


def course_of_track(track: Track) -> Course:
    """pipeline Track -> vision Course (plain arrays; vision never imports pipeline)."""
    gates = {
        gid: make_gate(gid, g.colour, g.pylons[:, :2], g.height, track.normal(gid), g.maneuver_after, g.design)
        for gid, g in track.gates.items()
    }
    return Course(gates, tuple(track.sequence()))


def telemetry_inputs(tel) -> tuple[Attitude | None, Positions | None]:
    """pipeline Telemetry -> vision Attitude (AHRS) and Positions (GPS north/east)."""
    a = tel.ahrs
    attitude = Attitude(a.time, a.column("roll"), a.column("pitch"), a.column("yaw")) if len(a) > 1 else None
    g = tel.gps
    gps = Positions(g.time, g.values[:, 0], g.values[:, 1]) if len(g) > 0 else None
    return attitude, gps


def pose_prior(tel, specs=None, recovery: float = GuideParams().recovery,
               until: float | None = None) -> tuple[PosePrior | None, str | None]:
    """The telemetry pass of guided detection (vision.guide): Filter 3 (the IMM, robust profile: GPS + AHRS +
    IMU + baro + airspeed, compiled kernels) forward over the whole log, its CG position and covariance, the
    horizontal position trusted except within ``recovery`` s of where the filter flagged GPS unreliable
    (model 2 more probable, or a GPS sample refused by the innovation gate); the AHRS heading and roll/pitch
    sigmas of the sensor specs (dynamic accuracy and the high-g-turn error at the measured load factor).
    ``until`` [s]: the pass ends there (the video's last frame; it starts with the log, where the filter
    starts from the first GPS fixes). Returns (None, reason) when the log cannot be filtered (the stage then
    runs unguided).  The bearings stay rotated with the AHRS attitude: the filter's attitude is ~ 9x less
    noisy from frame to frame (seed-2 race: heading differences over 20 ms 0.13 deg RMS against 1.15 deg),
    but GPS faults pull it, and a clip's passages timed with two attitude sources of different noise break
    the misfit test (measured on the demo race: 16 or 17 of 18 passages with it, 18 with the AHRS).
    """
    from estimation import model
    from estimation.constants import GRAVITY
    from pipeline.io.sensor_specs import SensorSpecs
    from pipeline.stages.estimate import baro_consider_variance, build_problem, forward

    specs = specs or SensorSpecs()
    if not len(tel.ahrs):
        return None, "no telemetry-guided detection (the log has no AHRS)"
    if until is not None:
        tel = tel.between(tel.start, until + recovery)
    try:
        problem = build_problem(tel, None, specs, "robust")
    except RacepathError as exc:
        return None, f"no telemetry-guided detection ({exc})"
    try:
        res = forward(problem, "imm")
    except (FloatingPointError, ValueError, np.linalg.LinAlgError) as exc:  # a log the filter cannot run on
        return None, f"no telemetry-guided detection (the telemetry pass failed: {exc})"
    flagged = [res.time[np.asarray(res.model_prob)[:, 1] > 0.5]] if res.model_prob is not None else []
    gps = res.innovations.get("gps")
    if gps is not None:
        flagged.append(gps.time[~gps.accepted])
    trusted = trusted_mask(res.time, np.concatenate(flagged) if flagged else np.zeros(0), recovery)
    t_a = tel.ahrs.time
    load = np.interp(t_a, problem.t_u, np.linalg.norm(problem.u[:, :3], axis=1)) / GRAVITY
    turn = np.interp(res.time, t_a, specs.ahrs_turn_sigma(t_a, load))
    heading = np.hypot(np.radians(specs.ahrs_yaw), turn)
    tilt = np.hypot(np.radians(specs.ahrs_roll_pitch), turn)
    pos = np.asarray(res.x)[:, model.POS]
    cov = no_shrink_while_distrusted(np.asarray(res.P)[:, model.POS, model.POS], trusted)
    # the altitude follows the baro, whose offset and drift no state carries: their variance (the specs') is on
    # the vertical, as on every estimate (estimate._add_baro_consider); without it the water-plane test
    # judged pylons against a height sigma of 0.65 m with the demo's baro 2-3 m off (its G9 passages lost)
    cov[:, 2, 2] += baro_consider_variance(problem, res.time)
    return PosePrior(np.asarray(res.time), pos, cov, trusted, heading, tilt), None


def no_shrink_while_distrusted(cov: np.ndarray, trusted: np.ndarray) -> np.ndarray:
    """Position covariances (K, 3, 3) whose horizontal part does not shrink within a run of distrusted
    instants: there the GPS is flagged unreliable, so no trustworthy horizontal information arrives and
    the error cannot have become smaller than it was.  The IMM's combined covariance does shrink there
    when its GPS-fault model loses probability to a biased fix (seed-1 race, 14-36 s excerpt: the major
    sigma fell from 53 m to 8 m at 29 s with the position 74 m off): each distrusted instant's horizontal
    covariance gets the isotropic term that brings its major sigma up to the run's largest so far."""
    out = cov.copy()
    major = np.linalg.eigvalsh(cov[:, :2, :2])[:, -1]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ~np.asarray(trusted, bool), [0]]).astype(np.int8)))
    for s, e in zip(edges[::2], edges[1::2], strict=True):  # each run of distrusted instants
        lift = np.maximum.accumulate(major[s:e]) - major[s:e]  # up to the run's largest so far
        out[s:e, :2, :2] += lift[:, None, None] * np.eye(2)
    return out


def lens_warning(video: Path, camera, camera_file) -> str | None:
    """The warning for a video with neither a calibration file nor a sidecar camera: the lens assumed, named."""
    from pipeline.io.sidecar import read_sidecar

    if camera_file is not None:
        return None
    side = read_sidecar(video)
    if side is not None and side.camera is not None:
        return None
    cy = camera.K[1, 2]
    rays, _ = camera.bearings(np.array([[-0.5, cy], [camera.width - 0.5, cy]]))
    hfov = np.degrees(np.arccos(np.clip(rays[0] @ rays[1], -1.0, 1.0)))
    k = ", ".join(f"{c:g}" for c in camera.dist)
    return (f"WARNING: {video.name} has no camera calibration (no --camera, no sidecar camera): assuming the "
            f"renderer's lens: {camera.model}, {hfov:.0f} deg horizontal field at {camera.width}x{camera.height}, "
            f"distortion [{k}], optical axis 5 deg below the body x axis; pass --camera FILE for another lens")


def _frame_total(video: Path) -> int:
    try:
        info = probe(video)
    except VideoError:
        return 0
    return info.frames or int(info.duration * info.fps)


def _boxes(frames, per_frame) -> Detections:
    """One Detections table from ``per_frame(k) -> [(box x0 y0 x1 y1, label, confidence)]`` over frames."""
    det_frame, mins, sizes, labels, conf = [], [], [], [], []
    for i, k in enumerate(frames):
        for (x0, y0, x1, y1), label, c in per_frame(k):
            det_frame.append(i)
            mins.append((x0, y0))
            sizes.append((x1 - x0, y1 - y0))
            labels.append(label)
            conf.append(c)
    return Detections(np.asarray(det_frame, int), np.asarray(mins, float).reshape(-1, 2),
                      np.asarray(sizes, float).reshape(-1, 2), tuple(labels), np.asarray(conf, float))


def _region_rows(fg):
    if fg is None:
        return []
    p = fg.prediction
    # GPS flagged unreliable: the regions grow with the covariance and candidates are judged by geometry only
    note = "" if p.trusted else ", GPS unreliable: water-plane test only"
    return [(tuple(b), f"{g} {'LR'[i]} {d:.0f} m{note}", 1.0) for b, g, i, d in zip(p.box, p.gate_id, p.index, p.range,
                                                                                  strict=True)]


def _detections_table(res) -> tuple[Detections, Detections | None, Detections | None, np.ndarray]:
    """Detections, predicted regions and rejected candidates (guided only), frame times."""
    frames = np.array(sorted(res.frame_times))
    frame_times = np.array([res.frame_times[k] for k in frames])
    detections = _boxes(frames, lambda k: [(d.blob.box, d.blob.colour, d.confidence)
                                           for d in res.detections.get(k, [])])
    if not res.guides:
        return detections, None, None, frame_times
    regions = _boxes(frames, lambda k: _region_rows(res.guides.get(k)))
    rejected = _boxes(frames, lambda k: [(d.blob.box, f"{d.blob.colour}: {why}", d.confidence)
                                         for d, why in (res.guides[k].rejected if k in res.guides else [])])
    return detections, regions, rejected, frame_times


def run_vision_stage(video: Path, track: Track, tel, video_offset: float, camera_file=None,
                     use_attitude: bool = USE_ATTITUDE, announce=None, guided: bool = True,
                     generic: bool = False) -> VisionOutput:
    """Detections, passages and camera fixes of ``video``; ``tel`` (optional) gives the AHRS and GPS priors
    and, with ``guided`` (the default), the telemetry pass of guided detection (:func:`pose_prior`);
    ``generic`` takes the paint-free detector (``vision.generic``) for the frames without attitude.

    The stage's messages are in ``VisionOutput.messages`` and, with ``announce``, each passed to
    ``announce("vision: ...")`` as well.  An
    undecodable video raises :class:`VideoUnreadable`.  Every returned fix is finite
    (``vision.stage.run_vision`` drops and counts degenerate ones)."""
    video = Path(video)
    camera = camera_for_video(video, camera_file)
    warning = lens_warning(video, camera, camera_file)
    attitude, gps = telemetry_inputs(tel) if tel is not None else (None, None)
    if not use_attitude:
        attitude = None
    pose, note = None, None
    if tel is not None and attitude is not None and guided:
        try:
            until = video_span(video)[1] - video_offset
        except (av.error.FFmpegError, IndexError, OSError):
            until = None
        pose, note = pose_prior(tel, until=until)
    bar = Progress("video", _frame_total(video))
    try:
        res = run_vision(video, course_of_track(track), camera, video_offset, attitude=attitude, gps=gps,
                         pose=pose, params=VisionParams(generic=generic), keep_detections=True,
                         progress=bar.update)
    except VideoError as exc:
        raise VideoUnreadable(str(exc)) from None
    finally:
        bar.close()
    if note:
        res.messages.insert(0, note)
    if pose is not None and res.guides:
        trusted = np.mean([fg.prediction.trusted for fg in res.guides.values()])
        counts = ", ".join(f"{n} {why}" for why, n in res.guide_counts.most_common())
        res.messages.append(f"telemetry-guided detection: position trusted in {100 * trusted:.0f} % of the frames; "
                            f"candidates: {counts or 'none'}")
    if warning:
        res.messages.insert(0, warning)
    fixes, bearings = fixes_frame(res.fixes), bearings_frame(res.bearings, camera)
    if tel is not None:
        fixes, bearings, note = within_telemetry(fixes, bearings, tel.start, tel.end)
        if note:
            res.messages.append(note)
    if announce is not None:
        for m in res.messages:
            announce(f"vision: {m}")
    detections, regions, rejected, frame_times = _detections_table(res)
    s = res.stats
    stats = {"frames_decoded": s.frames_decoded, "frames_failed": s.frames_failed,
             "frames_expected": s.frames_expected, "decode_errors": s.errors,
             "frames_with_pylons": res.frames_with_pylons, "fixes": len(fixes),
             "candidates": len(res.candidates), "rejected": dict(res.rejected),
             "guided": dict(res.guide_counts), "bearings": len(bearings)}
    return VisionOutput(fixes=fixes, video=VideoInfo(str(video), video_offset,
                        frame_times + video_offset), detections=detections, regions=regions,
                        rejected=rejected, frame_times=frame_times,
                        stats=stats, messages=list(res.messages), bearings=bearings)
