"""Telemetry-guided pylon detection: where each pylon of the course must appear in a frame, and which
detected blobs are those pylons.

Before the video, a pass over the telemetry (a GPS + AHRS + IMU filter: the pipeline runs it and hands
the result in as a :class:`PosePrior`) gives the CG position and its covariance at every instant.  With
the AHRS attitude of the frame, each gate's pylon (base on the water at down = 0, top at down = -H) is
predicted in the level frame of the camera: azimuth, horizontal range, elevations of base and top, and
their standard deviations by first-order propagation of the position covariance (the Jacobian of
azimuth and range with respect to the horizontal position) plus the AHRS heading error.  A detected
blob (its level-frame bearing from :func:`vision.geometry.pylon_bearings`) is **confirmed** when

1. *it stands on the water plane*: the depression of its base and the elevation of its top split the
   pylon's angular height as the camera's height above the water splits the pylon's height,
   ``-tan_base / (tan_top - tan_base) = h / H`` (independent of the range, hence of GPS: the height
   comes from the filter's barometric altitude; the tolerance includes the attitude's error in
   elevation, which moves both ends alike); a red roof, a boat's mast or a coloured fragment of a pylon
   does not;
2. with a trusted horizontal position, *it lies in a predicted region*: its azimuth within ``k`` sigma
   of a pylon of its colour, and its range from angular height within ``k`` sigma of that pylon's
   range (size consistent with range).  A candidate shorter than the pylon whose top and base lie
   inside the predicted pylon's span is confirmed as a *part* of it (``Verdict.partial``): its
   azimuth is the pylon's (the pylon is vertical), its angular height is not, so its range is only an
   upper bound downstream (``PylonObs.full_height`` False).

Otherwise it is **rejected with a reason** (:data:`REASONS`).  Where the filter flags the GPS as
unreliable (jamming, spoofing: IMM model 2, or GPS samples refused by the innovation gate) the
horizontal position does not tell which pylon a blob is: only test 1 applies (the attitude and the
barometric height do not depend on GPS), but the regions still come from the position covariance, which
the IMM's GPS offset states keep honest under jamming (the region grows with it; it is the whole frame
only when it reaches behind the camera or past +-90 deg).  A blob cut by the image edge has no
measurable base or top; it is judged on its azimuth alone (the passage: a pylon leaving the image).

Every tolerance is in :class:`vision.params.GuideParams` with its derivation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vision.course import Course
from vision.params import GuideParams

CONFIRMED = "confirmed"
REASONS = (
    "outside predicted regions",  # no pylon of its colour predicted at its azimuth
    "size inconsistent with range",  # the angular height gives a range off the predicted one
    "not on the water plane",  # base and top do not split the angular height as a standing pylon does
    "another sighting of a pylon found whole",  # a 'part' of a pylon this frame already shows whole
    "a part found by contrast alone",  # paint-agnostic (vision.region_contrast): only whole sightings are kept
)
ANOTHER_SIGHTING, PAINT_AGNOSTIC_PART = REASONS[3], REASONS[4]


@dataclass(frozen=True)
class PriorAt:
    position: np.ndarray  # (3,) CG, NED [m]
    cov: np.ndarray  # (3, 3) [m^2]
    trusted: bool  # horizontal position trusted (GPS not flagged unreliable near this instant)
    heading_sigma: float  # [rad] AHRS heading error
    tilt_sigma: float  # [rad] AHRS roll/pitch error


@dataclass(frozen=True)
class PosePrior:
    """The telemetry pass: CG position (K, 3) NED and its covariance (K, 3, 3) at times (K,) [s]; whether
    the horizontal position is trusted there (False where GPS was flagged unreliable); the AHRS heading
    and roll/pitch standard deviations (K,) [rad] the frames' attitude carries (sensor specs)."""

    time: np.ndarray
    position: np.ndarray
    cov: np.ndarray
    trusted: np.ndarray
    heading_sigma: np.ndarray
    tilt_sigma: np.ndarray

    def at(self, t: float) -> PriorAt | None:
        """The prior at ``t`` (linear interpolation), None outside the pass or where it is not finite."""
        if self.time.size < 2 or not self.time[0] <= t <= self.time[-1]:
            return None
        i = int(np.clip(np.searchsorted(self.time, t) - 1, 0, self.time.size - 2))
        w = (t - self.time[i]) / max(self.time[i + 1] - self.time[i], 1e-12)

        def lerp(a):
            return (1 - w) * a[i] + w * a[i + 1]

        out = PriorAt(lerp(self.position), lerp(self.cov), bool(self.trusted[i] and self.trusted[i + 1]),
                      float(lerp(self.heading_sigma)), float(lerp(self.tilt_sigma)))
        finite = (np.all(np.isfinite(out.position)) and np.all(np.isfinite(out.cov)) and np.isfinite(out.heading_sigma)
                  and np.isfinite(out.tilt_sigma))
        return out if finite else None  # a broken sample: that frame is detected unguided


@dataclass(frozen=True)
class Prediction:
    """The pylons of the course as this frame must show them (arrays over P pylons in view)."""

    gate_id: tuple[str, ...]
    index: np.ndarray  # (P,) 0 = left, 1 = right pylon of its gate (flight direction)
    colour: tuple[str, ...]
    height: np.ndarray  # (P,) [m] pylon height
    radius: np.ndarray  # (P,) [m] base radius (the gate's pylon design): the axis may be this far off the centre
    azimuth: np.ndarray  # (P,) [rad] level-frame azimuth from the camera
    sigma_az: np.ndarray  # (P,) [rad]
    range: np.ndarray  # (P,) [m] horizontal, camera to pylon axis
    sigma_range: np.ndarray  # (P,) [m]
    box: np.ndarray  # (P, 4) x0 y0 x1 y1 [px]: the search region (k sigma), clipped to the image
    inside: np.ndarray  # (P,) base and top (at the predicted pose) inside the image: both ends measurable
    trusted: bool
    height_above_water: float  # [m] camera centre
    sigma_height: float  # [m]
    tilt_sigma: float = 0.0  # [rad] attitude error in elevation (AHRS roll/pitch): shifts both ends alike


@dataclass(frozen=True)
class Verdict:
    status: str  # CONFIRMED or one of REASONS
    gate_id: str | None = None  # the predicted pylon it was matched to (confirmed, position trusted)
    index: int = -1
    partial: bool = False  # confirmed as a part of that pylon (shorter than it, inside its span): its
    #                        azimuth is the pylon's, its angular height is not (range an upper bound)


def predict(course: Course, prior: PriorAt, view, camera, p: GuideParams) -> Prediction:
    """Predicted pylons of one frame.  ``prior``: :meth:`PosePrior.at` of the frame time; ``view``: the
    frame's :class:`vision.geometry.View` (AHRS attitude)."""
    r_bn = view.r_cn @ camera.rotation.T
    c = np.asarray(prior.position, dtype=float) + r_bn @ camera.lever_arm  # camera centre, NED
    gates = list(course.gates.values())
    base = np.array([pl for g in gates for pl in g.pylons], dtype=float).reshape(-1, 2)  # (P, 2) north/east
    height = np.repeat(np.array([g.height for g in gates], dtype=float), 2)
    radius = np.repeat(np.array([0.5 * g.design.base_width for g in gates], dtype=float), 2)
    rel = base - c[:2]
    rng = np.hypot(rel[:, 0], rel[:, 1])
    az = np.arctan2(rel[:, 1], rel[:, 0])
    along = rel / np.maximum(rng, 1e-9)[:, None]
    perp = np.stack([-along[:, 1], along[:, 0]], axis=1)
    ph = prior.cov[:2, :2]
    h = float(-c[2])
    # first order in the horizontal position: d(az) = perp . dp / range, d(range) = along . dp; the AHRS
    # heading error adds directly, its roll/pitch error through the elevation (tan el x tilt).  Also where
    # the GPS is flagged unreliable: the robust profile's IMM then carries GPS offset states and its
    # position covariance grows with the jamming (docs/estimation.md), so the regions grow with it instead
    # of becoming the whole frame; only the judging is then by geometry alone (see judge)
    tan_el = np.maximum(np.abs(height - h), h) / np.maximum(rng, 1e-9)
    var_pos = np.einsum("pi,ij,pj->p", perp, ph, perp)
    var_att = prior.heading_sigma**2 + (prior.tilt_sigma * tan_el) ** 2 + p.camera_sigma**2
    sigma_az = np.sqrt(var_pos / np.maximum(rng, 1e-9) ** 2 + var_att)
    sigma_rng = np.sqrt(np.einsum("pi,ij,pj->p", along, ph, along))
    # the region's half-width: a position error k sigma across the line of sight turns the bearing by
    # asin(k sigma / range) (exact, not first order: it matters where sigma is tens of metres, GPS jammed);
    # a pylon inside the k-sigma position ellipse may be in any direction: the whole frame
    k = p.gate_sigmas
    half = np.hypot(np.arcsin(np.minimum(k * np.sqrt(var_pos) / np.maximum(rng, 1e-9), 1.0)), k * np.sqrt(var_att))
    major = np.sqrt(max(float(np.linalg.eigvalsh(ph)[-1]), 0.0))
    half = np.where(k * major >= rng, np.inf, half)
    tilt = float(np.hypot(prior.tilt_sigma, p.camera_sigma))
    box, inside = _regions(view, camera, c, base, height, radius, az, rng, half, sigma_rng, tilt, p)
    sel = np.flatnonzero(np.isfinite(box[:, 0]) & (rng > p.min_range))
    gid = [g.id for g in gates for _ in range(2)]
    colour = [g.colour for g in gates for _ in range(2)]
    return Prediction(tuple(gid[i] for i in sel), np.tile([0, 1], len(gates))[sel], tuple(colour[i] for i in sel),
                      height[sel], radius[sel], az[sel], sigma_az[sel], rng[sel], sigma_rng[sel], box[sel], inside[sel],
                      prior.trusted, h,
                      float(np.sqrt(max(prior.cov[2, 2], 0.0))), tilt)


def _regions(view, camera, c, base, height, radius, az, rng, half, sigma_rng, tilt, p: GuideParams):
    """Pixel box (P, 4) of each pylon's search region: base and top of the pylon at the azimuths
    az +- (``half`` + its base radius) and the ranges range +- k sigma_range, projected, and padded by
    k times the pixel error of the camera's tilt ``tilt`` [rad] (roll/pitch, 1 sigma; the heading's is in
    ``half``, the k-sigma azimuth half-width, inf for any direction): a pitch error moves a point by
    fy x tilt vertically, a roll error (about the optical axis) by its offset from the principal point
    x tilt across it, in quadrature; the whole image when ``half`` reaches +-90 deg or the region reaches
    behind the camera; NaN when no point of it is in front of the camera and inside the image.  And (P,)
    whether the pylon's base and top at the predicted pose are inside the image by ``p.end_px`` (else an
    end is cut or hidden: not measured)."""
    w, h_img = camera.width, camera.height
    whole = np.array([-0.5, -0.5, w - 0.5, h_img - 0.5])
    k = p.gate_sigmas
    da = np.minimum(half, np.pi / 2) + radius / np.maximum(rng, 1e-9)
    d = np.stack([np.maximum(rng - k * np.where(np.isfinite(sigma_rng), sigma_rng, 0.0), p.min_range), rng,
                  rng + k * np.where(np.isfinite(sigma_rng), sigma_rng, 0.0)], axis=1)  # (P, 3)
    a = az[:, None] + np.stack([-da, np.zeros_like(da), da], axis=1)  # (P, 3)
    aa = np.repeat(a, 3, axis=1)  # (P, 9): every azimuth x every range
    dd = np.tile(d, (1, 3))
    ne = c[:2] + np.stack([dd * np.cos(aa), dd * np.sin(aa)], axis=2)  # (P, 9, 2)
    down = np.broadcast_to(np.stack([np.zeros_like(height), -height], axis=1)[:, :, None], (len(base), 2, 9))
    pts = np.concatenate([np.broadcast_to(ne[:, None], (len(base), 2, 9, 2)), down[..., None]], axis=3)
    pix, ok = camera.project_camera((pts.reshape(-1, 3) - c) @ view.r_cn)
    pix, ok = pix.reshape(len(base), 18, 2), ok.reshape(len(base), 18)
    ends = pix[:, [4, 13]]  # base and top at the predicted azimuth and range
    m = p.end_px
    inside = (ok[:, 4] & ok[:, 13] & np.all((ends[..., 0] >= m - 0.5) & (ends[..., 0] <= w - 0.5 - m)
                                            & (ends[..., 1] >= m - 0.5) & (ends[..., 1] <= h_img - 0.5 - m), axis=1))
    # per pylon, over its points in front of the camera (masked, all pylons at once)
    any_ok = ok.any(axis=1)
    lo = np.where(ok[..., None], pix, np.inf).min(axis=1)  # (P, 2) x0 y0
    hi = np.where(ok[..., None], pix, -np.inf).max(axis=1)  # (P, 2) x1 y1
    seen = any_ok & ~((hi[:, 0] < whole[0]) | (hi[:, 1] < whole[1]) | (lo[:, 0] > whole[2]) | (lo[:, 1] > whole[3]))
    dx = np.where(ok, np.abs(pix[..., 0] - camera.K[0, 2]), 0.0).max(axis=1)  # >= 0: the fill changes no max
    dy = np.where(ok, np.abs(pix[..., 1] - camera.K[1, 2]), 0.0).max(axis=1)
    # the detected ends may lie end_px beyond the projected ones; the tilt error moves them all
    mx = p.end_px + k * tilt * dy
    my = p.end_px + k * tilt * np.hypot(camera.K[1, 1], dx)
    out = np.stack([np.maximum(lo[:, 0] - mx, whole[0]), np.maximum(lo[:, 1] - my, whole[1]),
                    np.minimum(hi[:, 0] + mx, whole[2]), np.minimum(hi[:, 1] + my, whole[3])], axis=1)
    out[~seen] = np.nan  # no point of the region in front of the camera and inside the image
    out[seen & ~ok.all(axis=1)] = whole  # part of the region behind the camera: it reaches the image edge
    out[half >= np.pi / 2] = whole
    return out, inside


def judge(colours, bearings, whole, pred: Prediction, p: GuideParams, tan_sigma: float) -> list[Verdict]:
    """A verdict per blob: ``colours`` (n,) their paint, ``bearings`` (n,) their
    :class:`vision.geometry.PylonBearing`, ``whole`` (n,) True when base and top are both measured (not
    cut by the image edge); ``tan_sigma``: the error of one end's elevation tangent (``p.end_px`` over the
    focal length)."""
    out = []
    k = p.gate_sigmas
    same_colour = {c: np.array([x == c for x in pred.colour], bool) for c in set(colours)}
    rng = np.maximum(pred.range, 1e-9)
    for colour, b, full in zip(colours, bearings, whole, strict=True):
        same = same_colour[colour]
        ang = b.tan_top - b.tan_base
        # both ends measured: the blob is not cut by the image edge and (position trusted) the pylon it
        # would be lies wholly inside the image: a near pylon is cut or hidden by the canopy frame
        measured = (bool(full) and ang > 0) & (pred.inside if pred.trusted else True)
        if np.any(measured):
            # standing on the water: -tan_base / (tan_top - tan_base) = h / H, whatever the range
            frac = -b.tan_base / ang
            # errors: each end's pixel error, the camera height's, and the attitude's error in elevation,
            # which moves both ends alike (a 1 deg pitch error on a far pylon 3 deg tall moves frac by 1/3)
            tol = k * np.sqrt(2.0 * (tan_sigma / ang) ** 2 + (pred.sigma_height / pred.height) ** 2
                              + (pred.tilt_sigma / ang) ** 2) + p.shortfall
            on_water = ~measured | (np.abs(frac - pred.height_above_water / pred.height) <= tol)
        else:
            on_water = np.ones(len(pred.colour), bool)
        if not pred.trusted:  # the position cannot tell which pylon it is: geometry only
            out.append(Verdict(CONFIRMED) if (same & on_water).any() or not same.any() else Verdict(REASONS[2]))
            continue
        d_az = np.abs(np.angle(np.exp(1j * (b.azimuth - pred.azimuth))))
        in_az = same & (d_az <= k * pred.sigma_az + pred.radius / rng)
        if not in_az.any():
            out.append(Verdict(REASONS[0]))
            continue
        if np.any(measured):
            # range from angular height vs the predicted range, in log: relative errors of both
            rel = np.hypot(np.sqrt(2.0) * tan_sigma / ang, pred.sigma_range / rng)
            size_ok = ~measured | (np.abs(np.log(pred.height / ang / rng)) <= k * rel + np.log1p(p.shortfall))
        else:
            size_ok = np.ones(len(pred.colour), bool)
        ok = in_az & size_ok & on_water
        partial = np.zeros_like(ok)
        if not ok.any() and np.any(measured):
            # a part of the predicted pylon (a coloured segment the walk could not extend, a pylon partly
            # hidden): its top and base inside the pylon's predicted span, within the errors of both
            h = pred.height_above_water
            top, base = (pred.height - h) / rng, -h / rng
            slack = k * np.sqrt(tan_sigma**2 + (pred.sigma_range / rng * np.abs(top)) ** 2
                                + (pred.sigma_height / rng) ** 2 + pred.tilt_sigma**2)
            partial = in_az & measured & (b.tan_top <= top + slack) & (b.tan_base >= base - slack)
            ok = partial
        if not ok.any():
            out.append(Verdict(REASONS[1] if not (in_az & size_ok).any() else REASONS[2]))
            continue
        j = int(np.argmin(np.where(ok, d_az / np.maximum(pred.sigma_az, 1e-12), np.inf)))
        out.append(Verdict(CONFIRMED, pred.gate_id[j], int(pred.index[j]), bool(partial[j])))
    return _one_sighting_per_pylon(out)


def _one_sighting_per_pylon(verdicts: list[Verdict]) -> list[Verdict]:
    """A pylon is one object: where a frame shows it whole (confirmed with both ends, size and range), a
    second candidate confirmed only as a *part* of it is not that pylon - the whole one already holds all of
    its parts (a part inside it is merged or dropped as a duplicate before judging), so the part lies beside
    it: another object inside the pylon's predicted span (a far pylon's fragment, a boat, a roof).  Kept, it
    starts a track of its own that then takes the pylon's next sighting (``solid-dusk-pinhole`` G3 lap 2: a
    14 px blob 4 deg beside the right pylon, confirmed as its part, took the pylon's track and the passage
    misfit)."""
    whole = {(v.gate_id, v.index) for v in verdicts if v.status == CONFIRMED and v.gate_id and not v.partial}
    return [Verdict(ANOTHER_SIGHTING) if v.status == CONFIRMED and v.partial and (v.gate_id, v.index) in whole else v
            for v in verdicts]


def trusted_mask(time: np.ndarray, flagged_times: np.ndarray, recovery: float) -> np.ndarray:
    """False within ``recovery`` seconds of any instant where the GPS was flagged unreliable."""
    time = np.asarray(time, dtype=float)
    flagged = np.sort(np.asarray(flagged_times, dtype=float))
    if flagged.size == 0:
        return np.ones(time.size, bool)
    i = np.searchsorted(flagged, time)  # the flags on either side of each instant
    after = flagged[np.minimum(i, flagged.size - 1)]
    before = flagged[np.maximum(i - 1, 0)]
    return np.minimum(np.abs(time - after), np.abs(time - before)) > recovery
