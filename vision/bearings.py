"""Per-frame bearings to identified pylons: every frame of an associated passage's pylon tracks.

The vision stage times a passage from a pair of pylon tracks (vision.pylon_tracks.GateTrack) and the
association names its gate and lap (vision.associate).  Each frame of those two tracks saw a known,
georeferenced pylon: this module turns them into bearing observations for the estimator, one per pylon
and frame: the camera-frame unit rays to the pylon's base and top ends.

The rays are the detector's (vision.geometry.PylonBearing.end_rays): the outline's two ends along the
axis, moved onto the plane through the camera centre that best holds the back-projected centre line (a
straight 3-D line lies in such a plane for any lens, however its image curves), in the camera frame.  So
they carry the pixels' information only: no AHRS attitude enters (the estimator has its own; rotating the
level-frame azimuth back with the AHRS put its roll error, up to several degrees after a high-g turn, into
the rays as a tilt of the pylon: +-6 px at the ends), and no straight-line fit in a curved fisheye image
(a line through the centre-line pixels put fisheye bases 2 px RMS across).  The 3-D points they see:

- the pylon's axis, base at (north, east, 0) and top at (north, east, -H) moved inward (towards the gate
  centre) by s H: s is the axis lean per metre of height, 0 for a symmetric cone (solid, banded), (base
  radius - top radius) / H for the asymmetric cone; from the track's pylon design when gates.yaml gives it
  (vision.course.PylonDesign.lean), else measured as the passage timing measures it (vision.passages:
  the median over the frames of the centre line's slope, PylonBearing.lean, / cos(beta), beta half the
  pylons' separation).

Only frames where both pylons are whole (base and top measured, not side-clipped) are used, and only
while the pair's geometry is continuous with the passage's fitted window (:func:`identified_bearings`).
And only a pylon that spans at most ``MAX_SPAN`` (the angle between its base and top rays): nearer, in the
last few tenths of a second before the gate, its base runs into what lies beside the aircraft on the water
(wakes, reflections, a blurred object) and the canopy frame, and the outline's base end is dragged along
with it, by tens of pixels and growing frame by frame (smoothly: no continuity test catches it, and the
filter follows it).  MEASURED on the three TUNING clips (bench/bench_bearing_noise.py, rows with an end
more than 6 px off): pylons spanning up to 15 deg 0-1 % (noon, overcast), 15-20 deg 0-1 %, 20-25 deg 8 %,
25-30 deg 17-19 %, 30-40 deg 27-71 %, beyond 40 deg 73-100 %; hence 20 deg (a 25 m pylon ~70 m away).
An angle, not pixels: the same for every resolution and lens.

The top end of a pylon whose top is in another paint than the gate's colour (the Air Gate's white tip:
the top 8 % of the height, white on the coloured fabric) is found only where that tip is resolved: the
colour mask misses it and the whole-pylon walk (vision.extent) must see it against the sky, mostly by its
chroma; in 4:2:0 video a chroma pixel covers 2 x 2 px, so only a tip at least ``TIP_MIN_PX`` = 4 px wide
(two chroma pixels) holds a whole chroma pixel for every phase of the sampling grid.  A narrower tip is
found in some frames and missed in others (the outline's top then at the tip's lower edge, 8 % of the
pylon's image length short).  MEASURED on the 640x360 demo (its tips 2-4.5 px wide; tuning clips at
1280x720: 3.4-9 px): rows with the top more than 2 px off along the axis, by span, 71-78 % at 5-10 deg
(tip ~2 px), 40 % at 10-12.5 deg, 8-16 % at 12.5-20 deg, against 0-5 % on the 1280x720 solid-noon-fisheye.
So where the tip is narrower than ``TIP_MIN_PX`` (its width from the design's top / height ratio and the
pylon's image length: no range needed) the top ray is modelled as seeing the middle of the tip, with the
tip's half-length as an along-axis sigma (``PylonBearingObs.top_sigma_px``): both outcomes then lie
within one sigma, whichever share of frames misses it (the minimax choice for a two-point ambiguity).
And only a frame whose two pylons' sizes agree with the gate (:func:`ranges_agree`: the range from a
pylon's angular height, H / span, the two at most the gate's width apart): from the first frame of a
passage's tracks a pylon's lower part can be veiled by the sun's lens glare and its base found at a ring
(the 640x360 demo, G5 of both laps: the left base 65-130 px high along the axis, 118 vs 190 m for a 14 m
gate); the continuity test above cannot see a fault that is there in every frame.
Time: the blob's centre row (rolling shutter) as the stage stamps it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

MAX_SPAN = np.radians(20.0)  # [rad] largest angle between a pylon's base and top rays used (module docstring)
# Along-axis pixel noise of an end at its edge's 50 % point (vision.ends), MEASURED on the three TUNING
# clips (bench/bench_bearing_noise.py; docs/estimation.md): pooled p68 0.89 px (base) / 0.39 px (top) -> 1 px
SIGMA_ALONG_PX = 1.0
TIP_MIN_PX = 4.0  # [px] narrowest top tip in another paint found in every frame: two 4:2:0 chroma pixels
DEFAULT_TIP = 0.08  # top part of the height in another paint when gates.yaml gives no design: the Air Gate's
#                     white tip (the solid design, vision.course.PylonDesign's default covers)


@dataclass(frozen=True)
class PylonBearingObs:
    time: float  # [s] telemetry clock, the blob's centre row
    frame: int
    gate_id: str
    lap: int
    pylon: int  # 0 = left, 1 = right pylon of its gate (flight direction)
    base: np.ndarray  # (3,) unit ray, camera frame, to the base end
    top: np.ndarray  # (3,) unit ray, camera frame, to the top end
    base_ned: np.ndarray  # (3,) the point the base ray sees [m, NED]
    top_ned: np.ndarray  # (3,) the point the top ray sees
    confidence: float
    rad_per_px: np.ndarray = None  # (2, 2) [rad/px] angle of one pixel at (base, top) x (across, along the
    #                                pylon's image axis): the lens' local scale, for the pixel noise model
    row_dt: np.ndarray = None  # (2,) [s] rolling shutter: the base's and the top's row times minus ``time``
    top_sigma_px: float = 0.0  # [px] along-axis sigma of the top end from an unresolved tip (module docstring)


def identified_bearings(candidates, slots, course, camera, frame_times: dict[int, float],
                        sigma_az_px: float = 1.0, sigma_end_px: float = 2.0, n_sigma: float = 5.0
                        ) -> list[PylonBearingObs]:
    """Bearing observations of the associated passages (``slots[i]`` >= 0: index into ``course.sequence``).

    Which frames: those of the passage's fitted window (the pair the passage was timed from), and before it
    the common frames of the two tracks as long as the pair's relative geometry continues smoothly:
    walking back frame by frame, the azimuth difference of the two pylons and each one's angular height
    must lie within ``n_sigma`` of the straight-line extrapolation of the two later frames a, b to it, c
    (c - a - s (a - b) with s = (a - c) / (b - a) in frames: noise sqrt(1 + (1 + s)^2 + s^2) x that of a
    value, sqrt(6) for consecutive frames, sqrt(26) across a gap of three, each frame's value with its own
    noise: the azimuth difference carries both pylons' ``sigma_az_px``, an angular height both ends'
    ``sigma_end_px``, each pixel the lens' angle there (:func:`pixel_scales`: a fisheye's or a wide pinhole's
    scale varies across the image); the gate's own motion over a few frames is far below it).
    A track that swapped objects (a far pylon of another gate, merged blobs) jumps there and is cut: the
    pair's relative geometry does not depend on the attitude, so this holds with GPS jammed too.
    """
    out = []
    f_px = float(camera.K[0, 0])
    for cand, slot in zip(candidates, slots, strict=True):
        if slot < 0:
            continue
        lap, gid = course.sequence[slot]
        gate = course.gates[gid]
        pairs = _pairs(cand)
        frames = sorted(pairs)
        if not frames:
            continue
        sd = _feature_sigmas(pairs, frames, camera, sigma_az_px, sigma_end_px)
        window = {int(f) for f in cand.window.frames}
        first = min((i for i, f in enumerate(frames) if f in window), default=len(frames))
        keep = [f for f in frames[first:] if f in window]
        i = first - 1
        while i >= 0 and len(keep) >= 2:
            f = frames[i]
            if keep[0] - f > 3:  # a gap of more than two missed frames: the chain ends
                break
            a, b, c = pairs[keep[0]].features, pairs[keep[1]].features, pairs[f].features
            s = (keep[0] - f) / max(keep[1] - keep[0], 1)
            noise = np.sqrt(sd[f] ** 2 + (1.0 + s) ** 2 * sd[keep[0]] ** 2 + s**2 * sd[keep[1]] ** 2)
            if np.any(np.abs(c - (a + s * (a - b))) > n_sigma * noise):
                break
            keep.insert(0, f)
            i -= 1
        known = gate.design.lean(gate.height)
        cos_b = np.cos(0.5 * np.abs(np.array([pairs[f].features[0] for f in keep])))
        ends_ned = []
        for pylon in range(2):
            ne = gate.pylons[pylon]
            if known is None:  # measured: d az / d tan(el) is the lean across the line of sight (+: rightwards)
                slope = float(np.median(np.array([pairs[f].obs[pylon].lean for f in keep]) / cos_b))
                s_in = slope if pylon == 0 else -slope  # inward: right for the left pylon, left for the right one
            else:
                s_in = known
            inward = gate.centre - ne
            top = ne + s_in * gate.height * inward / max(np.linalg.norm(inward), 1e-9)
            ends_ned.append((np.r_[ne, 0.0], np.r_[top, -gate.height]))
        for f in keep:
            if f not in frame_times or not ranges_agree(pairs[f].obs, gate, f_px):
                continue
            for pylon, o in enumerate(pairs[f].obs):
                rays = o.end_rays
                if span(rays[0], rays[1]) > MAX_SPAN:
                    continue
                out.append(PylonBearingObs(float(o.time), int(f), gid, int(lap), pylon, rays[0], rays[1],
                                           *ends_ned[pylon], float(o.confidence)))
    base, top = np.array([b.base for b in out]).reshape(-1, 3), np.array([b.top for b in out]).reshape(-1, 3)
    scales = pixel_scales(camera, base, top)
    rows = np.stack([camera.project_camera(base)[0][:, 1], camera.project_camera(top)[0][:, 1]], axis=1)
    t_frame = np.array([frame_times[b.frame] for b in out]).reshape(-1, 1)
    t_rows = t_frame + camera.readout_time * (rows + 0.5) / camera.height
    out = [replace(b, rad_per_px=s, row_dt=t - b.time) for b, s, t in zip(out, scales, t_rows, strict=True)]
    length_px = np.linalg.norm(camera.project_camera(top)[0] - camera.project_camera(base)[0], axis=1)
    out = [_unresolved_tip(b, course.gates[b.gate_id], n) for b, n in zip(out, length_px, strict=True)]
    return sorted(out, key=lambda b: (b.time, b.pylon))


def ranges_agree(obs, gate, f_px: float, sigma_along_px: float = SIGMA_ALONG_PX, n_sigma: float = 5.0) -> bool:
    """Whether the two pylons of a gate, seen in one frame, can be where their sizes put them.

    A vertical pylon of height H at horizontal range r spans s = atan(h / r) + atan((H - h) / r) from a
    camera at height h, i.e. H / r to within a relative (H / r)^2 / 3 (atan x = x - x^3 / 3; <= 4 % up to
    MAX_SPAN) for any h below the tops (the race's rule; 2 H up: 7 (H / r)^2 / 3, the 5-sigma noise covers
    it): r ~ H / s, from the two end rays alone (no attitude, no GPS).  The two pylons stand the gate's
    width w apart, so their ranges differ by at most w.  Tolerance: that model error (both ranges' of one
    sign: the larger one's), a tip missed on one pylon only (the top short by the tip's fraction of the
    height: that fraction of the range), and ``n_sigma`` times the two ranges' noise from both ends'
    along-axis pixel noise (dr / r = ds / s, ds = sqrt(2) sigma / f).  A pylon measured short (its lower
    part veiled by the sun's glare and the base found at a ring; a top cut off) or long (the base dragged
    along the water) breaks it."""
    sp = np.array([span(o.end_rays[0], o.end_rays[1]) for o in obs])
    if np.any(sp <= 0.0):
        return False
    r = gate.height / sp
    model = r.max() * (sp.max() ** 2 / 3.0 + tip_fraction(gate.design))  # one sign for both: the larger
    noise = r * np.sqrt(2.0) * sigma_along_px / (f_px * sp)
    return bool(abs(r[1] - r[0]) <= gate.width + model + n_sigma * np.hypot(*noise))


def tip_fraction(design) -> float:
    """The top part of the height in another paint than the gate's colour (vision.course.PylonDesign): a
    band reaching the top on coloured fabric, the stretch above the last coloured band on white fabric;
    ``DEFAULT_TIP`` for a design not given."""
    if not design.given:
        return DEFAULT_TIP
    if design.fabric == "white":
        return 1.0 - max((b for _, b in design.bands), default=0.0)
    return max((1.0 - a for a, b in design.bands if b >= 1.0), default=0.0)


def _unresolved_tip(b: PylonBearingObs, gate, length_px: float) -> PylonBearingObs:
    """The top of a pylon whose tip (other paint) is narrower than TIP_MIN_PX: the point at the tip's
    middle, its half-length [px] as the top's along sigma (module docstring)."""
    tip = tip_fraction(gate.design)
    if tip <= 0.0 or gate.design.top_width / gate.height * length_px >= TIP_MIN_PX:
        return b
    top = b.base_ned + (1.0 - 0.5 * tip) * (b.top_ned - b.base_ned)  # the axis is straight: exact for a lean
    return replace(b, top_ned=top, top_sigma_px=0.5 * tip * float(length_px))


@dataclass(frozen=True)
class _Pair:
    features: np.ndarray  # (3,): azimuth difference, angular height left, angular height right
    obs: tuple  # (left, right) PylonObs


def _pairs(cand) -> dict[int, _Pair]:
    """Frames where both pylons are whole and unbiased, with their end rays."""
    left = {o.frame: o for o in cand.gate.left.obs}
    out = {}
    for o2 in cand.gate.right.obs:
        o1 = left.get(o2.frame)
        if o1 is None or not (o1.full_height and o1.usable and o2.full_height and o2.usable):
            continue
        a1, a2 = o1.azimuth, o2.azimuth
        if not (np.isfinite(a1) and np.isfinite(a2)) or o1.end_rays is None or o2.end_rays is None:
            continue
        out[int(o2.frame)] = _Pair(np.array([np.angle(np.exp(1j * (a2 - a1))), o1.angular_height,
                                             o2.angular_height]), (o1, o2))
    return out


def _feature_sigmas(pairs, frames, camera, sigma_az_px: float, sigma_end_px: float) -> dict:
    """Per frame, the sigmas [rad] of the pair's features (azimuth difference, the two angular heights): the
    pixel sigmas through the lens' local angle of a pixel at each end (across: the azimuth, along: the ends)."""
    rays = np.array([[o.end_rays for o in pairs[f].obs] for f in frames])  # (F, pylon, end, 3)
    k = pixel_scales(camera, rays[:, :, 0].reshape(-1, 3), rays[:, :, 1].reshape(-1, 3)).reshape(len(frames), 2, 2, 2)
    az = sigma_az_px * k[:, :, :, 0].mean(axis=2)  # (F, pylon): one azimuth per pylon, across at its ends
    height = sigma_end_px * np.sqrt(np.sum(k[:, :, :, 1] ** 2, axis=2))  # (F, pylon): both ends along
    out = np.column_stack([np.hypot(az[:, 0], az[:, 1]), height[:, 0], height[:, 1]])
    return dict(zip(frames, out, strict=True))


def span(base: np.ndarray, top: np.ndarray) -> np.ndarray:
    """Angle [rad] between unit rays to a pylon's base and top (..., 3): how large it looks."""
    return np.arccos(np.clip(np.sum(np.asarray(base) * np.asarray(top), axis=-1), -1.0, 1.0))


def pixel_scales(camera, base: np.ndarray, top: np.ndarray) -> np.ndarray:
    """(n, 2, 2) angle [rad] of a one-pixel step at each end (base, top) across and along the pylon's image
    axis, through the lens model (pinhole: f / cos^2 radially, fisheye: ~ f; here exactly, by projection)."""
    n = len(base)
    if n == 0:
        return np.zeros((0, 2, 2))
    pix, _ = camera.project_camera(np.concatenate([base, top]))
    pb, pt = pix[:n], pix[n:]
    u = pt - pb
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-9)
    c = np.stack([-u[:, 1], u[:, 0]], axis=1)
    ends = np.stack([pb, pt], axis=1)  # (n, 2, 2)
    steps = np.stack([c, u], axis=1)  # (n, 2 directions, 2)
    a = ends[:, :, None, :] + 0.5 * steps[:, None, :, :]
    b = ends[:, :, None, :] - 0.5 * steps[:, None, :, :]
    ra, _ = camera.bearings(a.reshape(-1, 2))
    rb, _ = camera.bearings(b.reshape(-1, 2))
    ang = np.arccos(np.clip(np.sum(ra * rb, axis=1), -1.0, 1.0))
    return ang.reshape(n, 2, 2)
