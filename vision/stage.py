"""The vision stage, top to bottom: decode -> detect -> bearings -> tracks -> gates -> passages
-> association -> camera fixes.

Inputs are plain objects (vision.course.Course, the camera model, optional attitude and
GPS arrays from the telemetry); the pipeline command converts its Track and Telemetry.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from vision.associate import AssociationParams, Candidate, associate
from vision.bearings import identified_bearings
from vision.course import Course
from vision.decode import DecodeStats, iter_frames, prefetch
from vision.detect import Detection, detect_blobs, score_blob, with_ends
from vision.generic import NAMED_SRGB, generic_blobs
from vision.geometry import View, estimate_roll, pylon_bearings, rotation_from_euler
from vision.guide import CONFIRMED, PAINT_AGNOSTIC_PART, PosePrior, Prediction, PriorAt, judge, predict
from vision.horizon import horizon_attitude
from vision.params import DetectorParams, GuideParams, TimingParams, TrackerParams
from vision.passages import PassageWindow, fit_window, is_passage, passage_window
from vision.planes import Planes, planes_from_yuv
from vision.pylon_tracks import GateTrack, PylonObs, build_tracks, pair_tracks
from vision.region_contrast import region_blobs
from vision.timing import PassageFit, lever_arm_correction


@dataclass(frozen=True)
class Attitude:
    """AHRS Euler angles [rad] at times [s] (telemetry clock), interpolated on unwrapped angles."""

    time: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray

    def __post_init__(self):
        for name in ("roll", "pitch", "yaw"):
            object.__setattr__(self, name, np.unwrap(np.asarray(getattr(self, name), dtype=float)))
        object.__setattr__(self, "time", np.asarray(self.time, dtype=float))

    def at(self, t: float) -> tuple[float, float, float]:
        return (
            float(np.interp(t, self.time, self.roll)),
            float(np.interp(t, self.time, self.pitch)),
            float(np.interp(t, self.time, self.yaw)),
        )

    def covers(self, t: float) -> bool:
        return self.time.size > 0 and self.time[0] <= t <= self.time[-1]


@dataclass(frozen=True)
class Positions:
    """GPS north/east [m] at times [s]; used only as a hint for association."""

    time: np.ndarray
    north: np.ndarray
    east: np.ndarray
    max_gap: float = 1.0  # [s] no hint when the nearest fix is farther in time

    def at(self, t: float) -> np.ndarray | None:
        if self.time.size == 0:
            return None
        i = int(np.searchsorted(self.time, t))
        near = min(abs(self.time[min(i, self.time.size - 1)] - t), abs(self.time[max(i - 1, 0)] - t))
        if near > self.max_gap:
            return None
        return np.array([np.interp(t, self.time, self.north), np.interp(t, self.time, self.east)])


@dataclass
class FrameGuide:
    """What the telemetry-guided detector saw in one frame: the predicted pylons (search regions) and
    the candidates it rejected, each with its reason (vision.guide.REASONS)."""

    prediction: Prediction
    rejected: list[tuple[Detection, str]]
    partial: int = 0  # confirmed candidates that are a part of their pylon (vision.guide.Verdict.partial)


@dataclass(frozen=True)
class VisionParams:
    detector: DetectorParams = field(default_factory=DetectorParams)
    guide: GuideParams = field(default_factory=GuideParams)
    tracker: TrackerParams = field(default_factory=TrackerParams)
    timing: TimingParams = field(default_factory=TimingParams)
    association: AssociationParams = field(default_factory=AssociationParams)
    # without telemetry, the generic detector (vision.generic: no paint model) and the horizon's level frame
    # (vision.horizon) instead of the colour windows and the roll from the detections; off by default: measured
    # on 9 evaluation clips it finds 25 of 54 passages by gate against 23, 8 to a wrong gate against 11, but
    # times them worse (docs/vision.md)
    generic: bool = False


@dataclass(frozen=True)
class CameraFix:
    time: float  # CG crossing [s, telemetry clock]
    gate_id: str
    lap: int
    north: float
    east: float
    cov: np.ndarray  # (2, 2) [m^2]
    frame_first: int
    frame_last: int
    confidence: float
    lateral_offset: float  # CG lateral position in the gate, + right of the flight direction [m]
    sigma_time: float  # [s]
    speed: float  # [m/s]


@dataclass(frozen=True)
class PassageCandidate:
    gate: GateTrack
    window: PassageWindow
    fit: PassageFit  # the course-free fit (nominal width, heading fitted)
    heading: float  # [rad] flight direction through the gate (true with attitude, NaN without)


@dataclass
class VisionResult:
    fixes: list[CameraFix]
    candidates: list[PassageCandidate]
    detections: dict[int, list[Detection]]  # frame -> detections (kept when asked)
    frame_times: dict[int, float]
    stats: DecodeStats
    frames_with_pylons: int = 0
    messages: list[str] = field(default_factory=list)
    rejected: Counter = field(default_factory=Counter)  # degenerate passage fits and fixes, by reason
    guides: dict[int, FrameGuide] = field(default_factory=dict)  # frame -> guided detection (kept when asked)
    guide_counts: Counter = field(default_factory=Counter)  # candidates confirmed / rejected by reason
    bearings: list = field(default_factory=list)  # vision.bearings.PylonBearingObs of the associated passages


def frame_observations(
    planes: Planes, colours, camera, attitude_rpy, t_frame, frame, p: DetectorParams, prior_roll,
    guide: tuple[Course, PriorAt, GuideParams] | None = None, generic: bool = False,
) -> tuple[list[Detection], list[PylonObs], float | None, FrameGuide | None]:
    """Detections and their level-frame bearings in one frame.  Returns also the roll used and, with
    ``guide`` (the course, the telemetry pass at this frame and the tolerances; attitude known), the
    predicted pylons and the candidates the prediction rejected (vision.guide): only confirmed
    candidates become detections.  Without attitude: the colour windows with the roll from the detections
    (``prior_roll``: the last frame's), or with ``generic`` the generic detector (vision.generic) with the
    horizon's roll and pitch (vision.horizon, searched about ``prior_roll``)."""
    view = View.from_attitude(camera, *attitude_rpy) if attitude_rpy is not None else None
    prediction = predict(guide[0], guide[1], view, camera, guide[2]) if guide is not None and view is not None else None
    fg = FrameGuide(prediction, []) if prediction is not None else None
    agnostic = False
    if view is not None:
        # guided: only the predicted pylons' search regions are scanned (none predicted in view: nothing);
        # where GPS is flagged unreliable the regions grow with the position covariance (vision.guide)
        regions = None
        if prediction is not None:
            regions = {c: prediction.box[[x == c for x in prediction.colour]] for c in set(prediction.colour)}
        blobs = detect_blobs(planes, colours, p, view.vertical_at, regions, ends=False)
        agnostic = prediction is not None and prediction.trusted and guide[2].paint_agnostic
        if not blobs and not (agnostic and len(prediction.gate_id)):
            return [], [], prior_roll, fg  # nothing found and no region the paint-agnostic search may take
        roll = attitude_rpy[0]
    elif generic:
        # no attitude, generic: the level frame from the horizon (the last frame's roll where none is seen, pitch
        # level); the generic detector (no paint model) takes its thin-object contrast across the image of the
        # horizontal
        level = horizon_attitude(planes, camera, prior_roll)
        roll, pitch = level if level is not None else (prior_roll, 0.0)
        horizontal = None
        if roll is not None:
            view = View(camera, rotation_from_euler(roll, pitch, 0.0) @ camera.rotation)
            down = view.vertical_at(np.array([[0.5 * camera.width, 0.5 * camera.height]]))[0]
            horizontal = np.array([-down[1], down[0]])
        blobs = generic_blobs(planes, colours, p, horizontal)
        if not blobs:
            return [], [], roll, fg
        if view is None:  # no horizon seen yet: the roll that makes the thin, whole blobs vertical
            thin = [b for b in blobs if b.length >= 3.0 * b.thickness and not b.touches_border]
            roll = estimate_roll(thin or blobs, camera, None)
            view = View(camera, rotation_from_euler(roll, 0.0, 0.0) @ camera.rotation)
    else:
        # no attitude: the last frame's roll (pitch level) gives the vertical that bridges the white rings and
        # merges stacked segments (roll changes by a few degrees a frame); none, or nothing found: without it
        blobs = []
        if prior_roll is not None:
            prior_view = View(camera, rotation_from_euler(prior_roll, 0.0, 0.0) @ camera.rotation)
            blobs = detect_blobs(planes, colours, p, prior_view.vertical_at, ends=False)
        if not blobs:
            blobs = detect_blobs(planes, colours, p, None, ends=False)
        if not blobs:
            return [], [], prior_roll, fg
        # thin, whole blobs vote: a long edge across the frame (canopy, a boat wake) touches the border
        thin = [b for b in blobs if b.length >= 3.0 * b.thickness and not b.touches_border]
        if thin or prior_roll is None:
            roll = estimate_roll(thin or blobs, camera, prior_roll)
        else:  # only pylons cut by the border (the passage) or edges: the roll of the last frame holds
            roll = prior_roll
        view = View(camera, rotation_from_euler(roll, 0.0, 0.0) @ camera.rotation)
    verticals = view.vertical_at(np.array([b.centre for b in blobs]))
    scored = [(blob, score_blob(blob, p, vert)) for blob, vert in zip(blobs, verticals, strict=True)]
    scored = [(blob, conf) for blob, conf in scored if conf >= p.min_confidence]
    if not (generic and attitude_rpy is None):  # the colour windows' blobs: sub-pixel ends of those kept only
        scored = list(zip(with_ends(planes, [bl for bl, _ in scored], p), [c for _, c in scored], strict=True))
    bearings = pylon_bearings([bl for bl, _ in scored], view)
    if fg is not None and (scored or agnostic):
        verdicts = _judged(scored, bearings, prediction, camera, guide[2])
        if agnostic:
            scored, bearings, verdicts = _paint_agnostic(planes, scored, bearings, verdicts, prediction, camera, view,
                                                         p, guide[2], fg)
    else:
        verdicts = [None] * len(scored)
    dets, obs = [], []
    for (blob, conf), b, verdict in zip(scored, bearings, verdicts, strict=True):
        if not np.isfinite(b.azimuth):
            continue
        if verdict is not None and verdict.status != CONFIRMED:
            fg.rejected.append((Detection(blob, conf), verdict.status))
            continue
        full = b.full_height and not (verdict is not None and verdict.partial)
        if verdict is not None and verdict.partial:
            fg.partial += 1
        t = t_frame + camera.readout_time * (blob.centre[1] + 0.5) / camera.height  # rolling shutter row
        dets.append(Detection(blob, conf))
        obs.append(
            PylonObs(frame, t, blob.colour, b.azimuth, b.tan_top, b.tan_base, full, b.usable, conf,
                     blob.box, len(dets) - 1, b.tan_mid, b.lean, b.end_rays)
        )
    return dets, obs, roll, fg


def _judged(scored, bearings, prediction, camera, gp: GuideParams):
    """The guide's verdicts (vision.guide.judge) of scored blobs."""
    m = 2.0 * gp.end_px  # an end this close to the image edge may be cut: not measured
    whole = [not bl.touches_border and bl.box[0] >= m - 0.5 and bl.box[1] >= m - 0.5
             and bl.box[2] <= camera.width - 0.5 - m and bl.box[3] <= camera.height - 0.5 - m for bl, _ in scored]
    return judge([bl.colour for bl, _ in scored], bearings, whole, prediction, gp, gp.end_px / float(camera.K[1, 1]))


def _paint_agnostic(planes, scored, bearings, verdicts, prediction, camera, view, p: DetectorParams, gp: GuideParams,
                    fg: FrameGuide):
    """Where the colour windows gave no whole sighting of a predicted pylon (cut by the image edge: none), its
    region's thin objects in contrast whatever their paint (vision.region_contrast); judged with the colour
    windows' blobs (a whole sighting makes their parts of that pylon duplicates), and only a sighting of a
    pylon not already seen, not a part, is kept; the rest are rejected with their reason."""
    seen = {(v.gate_id, v.index) for v in verdicts if v.status == CONFIRMED and v.gate_id and not v.partial}
    which = [j for j in range(len(prediction.gate_id)) if (prediction.gate_id[j], int(prediction.index[j])) not in seen]
    extra = region_blobs(planes, prediction, which, camera, view, p, gp) if which else []
    if extra:
        verticals = view.vertical_at(np.array([b.centre for b in extra]))
        extra = [(b, c) for b, v in zip(extra, verticals, strict=True)
                 if (c := score_blob(b, p, v)) >= p.min_confidence]
    if not extra:
        return scored, bearings, verdicts
    n = len(scored)
    scored = scored + extra
    bearings = bearings + pylon_bearings([b for b, _ in extra], view)
    verdicts = _judged(scored, bearings, prediction, camera, gp)
    for i in range(n, len(scored)):
        v = verdicts[i]
        if v.status == CONFIRMED and (v.partial or (v.gate_id, v.index) in seen):
            fg.rejected.append((Detection(*scored[i]), PAINT_AGNOSTIC_PART))
            verdicts[i] = None
    keep = [i for i in range(len(scored)) if i < n or verdicts[i] is not None]
    return [scored[i] for i in keep], [bearings[i] for i in keep], [verdicts[i] for i in keep]


def _design_leans(course: Course) -> dict[str, float | None]:
    """Per colour, the pylons' axis lean from the track's designs when all its gates give one and agree
    (vision.course.PylonDesign.lean), else None: measured from the frames (the passage is not yet a gate)."""
    out: dict[str, set] = {}
    for g in course.gates.values():
        lean = g.design.lean(g.height)
        out.setdefault(g.colour, set()).add(None if lean is None else round(lean, 6))
    return {c: next(iter(v)) if len(v) == 1 else None for c, v in out.items()}


def design_reach(course: Course, p: DetectorParams) -> DetectorParams:
    """The detector with the whole-pylon walk's reach for the track's pylon designs: from a colour group as
    long as the design's longest coloured part (a fraction f of the height) the rest of the pylon lies
    within (1 - f) / f of its length beyond its ends (vision.extent); the default design's 1/4 gives 3."""
    fractions = [g.design.coloured_fraction() for g in course.gates.values() if g.design.given]
    if not fractions:
        return p
    default = [0.25] if any(not g.design.given for g in course.gates.values()) else []
    f = min(fractions + default)
    return dataclasses.replace(p, extent_search=(1.0 - f) / f)


def _widths(course: Course) -> dict[str, tuple[float, float]]:
    out: dict[str, list[float]] = {}
    for g in course.gates.values():
        out.setdefault(g.colour, []).append(g.width)
    return {c: (min(w), max(w)) for c, w in out.items()}


def find_candidates(
    frames_obs: list[list[PylonObs]], course: Course, camera, fps: float, with_attitude: bool, params: VisionParams,
    rejected: Counter | None = None,
) -> list[PassageCandidate]:
    """Tracks -> gate pairs -> passage fits with the course-free model (nominal width, heading fitted)."""
    widths = _widths(course)
    heights = [g.height for g in course.gates.values()] or [params.detector.pylon_height]
    tracks = build_tracks(frames_obs, params.tracker, float(np.median(heights)))
    # the detector reports the whole pylon, base to top (vision.extent), whatever its paint
    gates = pair_tracks(tracks, widths, float(np.median(heights)), params.tracker, exclusive=False)
    sigma = params.timing.sigma_bearing_px / float(camera.K[0, 0])
    leans = _design_leans(course)
    out = []
    for g in gates:
        if len(g.frames) < params.tracker.min_pair_frames:
            continue
        w = passage_window(g, params.timing, leans.get(g.colour))
        if w is None:
            continue
        width = float(np.mean(widths[g.colour]))
        fit = fit_window(w, width, sigma, None, params.timing, rejected)
        if not is_passage(fit, w, width, fps, params.timing):
            continue
        heading = float(np.angle(np.exp(-1j * fit.heading))) if with_attitude else np.nan
        out.append(PassageCandidate(g, w, fit, heading))
    distinct = _distinct(out, 1.0 / max(fps, 1.0))
    if not with_attitude:
        # without the AHRS the residuals are the roll estimated per frame and the fitted heading drift, larger in
        # banked approaches (measured 1.6-12 mrad on the true passages of one clip): no clip-wide noise to test
        # against (docs/vision.md step 3)
        return distinct
    return _consistent(distinct, params.timing.max_misfit_ratio, rejected, sigma)


def _consistent(cands: list[PassageCandidate], ratio: float, rejected: Counter | None,
                floor: float = 0.0) -> list[PassageCandidate]:
    """Passages whose bearing residual RMS is within ``ratio`` x the clip's median one: the pixel noise of
    one clip is common to its passages, a pair mixing two pylons or a track that swapped objects misfits.
    The median is taken no lower than ``floor``, the bearing noise the fits assume (1 px): on a clean clip
    good fits reach below it, and a fit within twice the assumed noise is no misfit."""
    if len(cands) < 3:
        return cands
    typical = max(float(np.median([c.fit.rms_residual for c in cands])), floor)
    kept = [c for c in cands if c.fit.rms_residual <= ratio * typical]
    if rejected is not None and len(kept) < len(cands):
        rejected["misfit"] += len(cands) - len(kept)
    return kept


def _distinct(cands: list[PassageCandidate], frame: float) -> list[PassageCandidate]:
    """One candidate per passage: pairs sharing a track, or crossing a same-colour gate within a frame of
    each other, time one passage; the one fitted on the most frames is kept."""
    cands = sorted(cands, key=lambda c: -len(c.window.times))
    kept: list[PassageCandidate] = []
    for c in cands:
        ids = {c.gate.left.id, c.gate.right.id}
        if any((ids & {k.gate.left.id, k.gate.right.id} and abs(k.fit.t_cross - c.fit.t_cross) < 0.5)
               or (k.gate.colour == c.gate.colour and abs(k.fit.t_cross - c.fit.t_cross) < frame) for k in kept):
            continue
        kept.append(c)
    return sorted(kept, key=lambda c: c.fit.t_cross)


def make_fix(
    cand: PassageCandidate, gate, lap: int, camera, attitude: Attitude | None, params: VisionParams,
    rejected: Counter | None = None,
) -> CameraFix | None:
    """Refit with the identified gate (its width; its true flight direction when azimuths are true),
    correct for the lever arm, and build the fix with its covariance."""
    sigma = params.timing.sigma_bearing_px / float(camera.K[0, 0])
    heading = float(np.arctan2(gate.normal[1], gate.normal[0])) if attitude is not None else None
    fit = fit_window(cand.window, gate.width, sigma, heading, params.timing, rejected) or cand.fit
    if attitude is not None:
        r_bn = rotation_from_euler(*attitude.at(fit.t_cross))
        lever = r_bn @ camera.lever_arm
    else:
        n, r = gate.normal, gate.right
        lever = np.r_[camera.lever_arm[0] * n + camera.lever_arm[1] * r, camera.lever_arm[2]]
    t_cg, lat_cg = lever_arm_correction(fit.t_cross, fit.lateral, fit.speed, lever, gate.normal)
    point = gate.centre + lat_cg * gate.right
    s_along = fit.speed * fit.sigma_t
    # the bearings are only as true as the heading they are rotated with: an AHRS heading error shifts
    # the fitted lateral position by (range x error); without attitude the heading is fitted instead
    ranges = fit.speed * (fit.t_cross - cand.window.times)
    heading_sigma = params.timing.ahrs_heading_sigma if attitude is not None else 0.0
    s_lat = float(np.hypot(fit.sigma_lateral, heading_sigma * np.sqrt(np.mean(ranges**2))))
    cov = s_along**2 * np.outer(gate.normal, gate.normal) + s_lat**2 * np.outer(gate.right, gate.right)
    if not (np.all(np.isfinite(point)) and np.all(np.isfinite(cov)) and np.isfinite(t_cg)):
        if rejected is not None:
            rejected["non_finite_fix"] += 1
        return None
    return CameraFix(
        t_cg, gate.id, lap, float(point[0]), float(point[1]), cov, int(cand.window.frames[0]),
        int(cand.window.last_frame), cand.window.confidence, float(lat_cg), fit.sigma_t, fit.speed,
    )


def run_vision(
    video,
    course: Course,
    camera,
    video_offset: float = 0.0,
    attitude: Attitude | None = None,
    gps: Positions | None = None,
    pose: PosePrior | None = None,
    params: VisionParams | None = None,
    keep_detections: bool = False,
    max_frames: int | None = None,
    progress=None,
) -> VisionResult:
    """Camera fixes of a video (see the module docstring).  Raises vision.decode.VideoError for a file
    that is not a readable video.  ``progress(n)`` (optional) is called once per decoded frame with n = 1.
    ``pose`` (the telemetry pass, with ``attitude``): telemetry-guided detection (vision.guide)."""
    params = params or VisionParams()
    params = dataclasses.replace(params, detector=design_reach(course, params.detector))
    stats = DecodeStats()
    # the colour windows know the paints of vision.params; the generic detector (no telemetry) a colour by its
    # name's hue (vision.generic.NAMED_SRGB)
    generic = params.generic and attitude is None
    known = NAMED_SRGB if generic else params.detector.colours
    colours = sorted(c for c in course.colours if c in known)
    messages = []
    unknown = sorted(course.colours - set(colours))
    if unknown:
        messages.append(f"no colour model for pylon colour(s) {', '.join(unknown)}: their gates are not detected")
    frames_obs: list[list[PylonObs]] = []
    detections: dict[int, list[Detection]] = {}
    frame_times: dict[int, float] = {}
    prior_roll = None
    sized = None
    with_pylons = 0
    guides: dict[int, FrameGuide] = {}
    guide_counts: Counter = Counter()
    for k, fr in enumerate(prefetch(iter_frames(video, video_offset, stats))):
        if max_frames is not None and k >= max_frames:
            break
        if sized is None:
            h, w = fr.y.shape
            sized = camera if (camera.width, camera.height) == (w, h) else camera.resized((w, h))
            if sized is not camera:
                messages.append(f"camera calibration {camera.width}x{camera.height} scaled to the video's {w}x{h}")
        frame_times[fr.index] = fr.time
        planes = planes_from_yuv(fr.y, fr.u, fr.v, fr.full_range)
        rpy = attitude.at(fr.time) if attitude is not None and attitude.covers(fr.time) else None
        prior = pose.at(fr.time) if pose is not None and rpy is not None else None
        guide = (course, prior, params.guide) if prior is not None else None
        dets, obs, prior_roll, fg = frame_observations(
            planes, colours, sized, rpy, fr.time, fr.index, params.detector, prior_roll, guide, generic
        )
        with_pylons += bool(obs)
        if fg is not None:
            guide_counts[CONFIRMED] += len(dets) - fg.partial
            if fg.partial:
                guide_counts["confirmed as part of a pylon"] += fg.partial
            guide_counts.update(reason for _, reason in fg.rejected)
        if keep_detections:
            detections[fr.index] = dets
            if fg is not None:
                guides[fr.index] = fg
        frames_obs.append(obs)
        if progress is not None:
            progress(1)
    if sized is None:
        messages.append("no decodable frame: no fixes")
        return VisionResult([], [], detections, frame_times, stats, 0, messages)
    cands, fixes, bearings, rejected = passages_of(frames_obs, frame_times, course, sized, attitude, gps, params)
    if not fixes:
        messages.append("no gate passage found in the video: the set of fixes is empty")
    elif attitude is None and len({lap for lap, _ in course.sequence}) > 1:
        messages.append("without telemetry the lap of a passage is not observable (every lap passes the same gates "
                        "in the same order): the gates are identified by colour and order, the laps counted from the "
                        "earliest that fits; give the telemetry to tell the laps apart")
    return VisionResult(fixes, cands, detections, frame_times, stats, with_pylons, messages, rejected, guides,
                        guide_counts, bearings)


def passages_of(frames_obs: list[list[PylonObs]], frame_times: dict[int, float], course: Course, sized,
                attitude: Attitude | None, gps: Positions | None, params: VisionParams):
    """What follows the per-frame path: tracks -> passages -> association -> fixes and bearings.  Returns
    (candidates, fixes, bearings, rejected counts).  Depends on the frames only through their
    observations (benches replay it on kept observations)."""
    times = np.array(sorted(frame_times.values()))
    fps = 1.0 / float(np.median(np.diff(times))) if times.size > 1 else 30.0
    rejected: Counter = Counter()
    cands = find_candidates(frames_obs, course, sized, fps, attitude is not None, params, rejected)
    hints = [
        Candidate(c.fit.t_cross, c.gate.colour, c.heading, gps.at(c.fit.t_cross) if gps is not None else None,
                  c.fit.speed)
        for c in cands
    ]
    span = (float(attitude.time[0]), float(attitude.time[-1])) if attitude is not None else None
    slots = associate(hints, course, params.association, span)
    fixes = []
    for cand, slot in zip(cands, slots, strict=True):
        if slot < 0:
            continue
        lap, gid = course.sequence[slot]
        fix = make_fix(cand, course.gates[gid], lap, sized, attitude, params, rejected)
        if fix is not None:
            fixes.append(fix)
    bearings = identified_bearings(cands, slots, course, sized, frame_times)
    return cands, fixes, bearings, rejected
