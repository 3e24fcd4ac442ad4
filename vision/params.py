"""Every tunable of the vision stage, in one place, with units and the reason for its value.

The values follow from colour physics and the geometry of the course, not from a fit
to the test fixtures:

* Paint: under white light the hue and saturation of a surface do not change with its
  illumination, only its value does.  The RBAR blue paint (vision.scene.PAINT) has hue
  216 deg; lit by sun and sky in the renderer its pixels have hue 212-220 deg,
  saturation 0.64-0.9 (the shaded side is lit by the blue sky: lower), value 0.41-0.75.
  The background that comes close is the sea (hue 202-214 deg, median 208, saturation
  up to 0.86) and the sky (hue 208-214 deg, saturation <= 0.7).  Hue separates them:
  blue = hue 212-226 deg, saturation >= 0.70, value >= 0.36.  Red paint (hue 0 deg,
  saturation 0.84 lit, >= 0.68 shaded) has no natural neighbour over the water.
  Measured on the renderer's id buffer (pixels painted by a pylon vs all others, 24
  views in all directions, 640x360): 93 % of the blue paint pixels pass and ~ 1000 of
  780 000 background pixels do (isolated wave glints, removed by the minimum blob area);
  red: 99.7 % and 29.
* Size: a pylon of height H = 25 m tapers from 5 m at the base to 1 m at the top
  (RBAR air gate); its painted part (6-92 % of the height, between the dark skirt and
  the white top) is ~ 4.5 times taller than its widest part.  A 20 px tall pylon is
  4 px wide at the base at full resolution, 2 px at the half resolution where
  segmentation runs, ~ 10-20 px of area: blobs under 3 px are noise (wave glints).
* Range consistency: two pylons at horizontal distances d1, d2 and azimuth
  separation dbeta are a gate only if the law of cosines gives a width within the
  track's widths (RBAR gates are 12-15 m).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from estimation.constants import GRAVITY


@dataclass(frozen=True)
class ColourRange:
    """A paint in HSV: hue window [deg, 0-360, may wrap through 0], minimum saturation and value [0-1]."""

    hue_lo: float
    hue_hi: float
    sat_min: float
    val_min: float


def _default_mixed() -> dict[str, ColourRange]:
    """Thin far pylons: every pixel mixes the paint with the blue background (4:2:0 chroma is half
    resolution), which pulls the hue towards the background's (red through magenta, 300 deg) and
    lowers the saturation; ~ 50 % paint is kept.  Used for the scan and for small regions only, where
    the deep sky (saturation up to 0.7, but one large region) cannot be mistaken for a thin blob."""
    return {
        "red": ColourRange(300.0, 18.0, 0.35, 0.28),
        "blue": ColourRange(212.0, 232.0, 0.62, 0.36),
    }


def _default_colours() -> dict[str, ColourRange]:
    return {
        "red": ColourRange(346.0, 14.0, 0.60, 0.30),
        "blue": ColourRange(212.0, 226.0, 0.70, 0.36),
    }


@dataclass(frozen=True)
class DetectorParams:
    """Pylon detector parameters (units in the comments; pixels are full-resolution pixels).

    A scan at the chroma resolution of 4:2:0 (half the image in each direction: where H.264
    keeps colour) with loosened thresholds proposes regions; each region is segmented at
    full resolution (full luma, chroma upsampled) with the paint's thresholds.
    """

    colours: dict[str, ColourRange] = field(default_factory=_default_colours)
    mixed: dict[str, ColourRange] = field(default_factory=_default_mixed)
    small_region: float = 64.0  # [px] scanned components up to this size are segmented with ``mixed``
    scan_hue_margin: float = 2.0  # [deg] wider hue window for the hysteresis growth
    scan_min_area: int = 3  # [chroma px] components kept by the scan (a 20 px pylon has ~ 5-10)
    roi_margin: float = 6.0  # [px] added around each scanned component (the stacked segment beyond a ring)
    axis_samples: int = 12  # centre-line points per blob for its bearing (the pylon's axis, curved by the lens)
    max_width_deviation: float = 0.2  # relative width off the taper line: that part of the pylon is occluded
    close_px: int = 7  # [px] closing along the vertical: bridges white rings (6 % of the height) of pylons up to
    #                    ~ 100 px tall; larger rings are bridged by segment merging
    grow_px: int = 1  # [px] hysteresis: loosened pixels this close to strict ones join the mask
    grow_loosen: float = 0.65  # loosened saturation = this x the paint's (a 50 % mix of paint and horizon sky)
    min_area: int = 6  # [px] smallest blob worth a look (a 20 px pylon covers ~ 40 px; glints 1-4 px)
    min_length: float = 12.0  # [px] shortest pylon (long axis) reported
    min_elongation: float = 3.0  # length / (mean width - chroma_blur_px); a painted pylon: ~ 8
    chroma_blur_px: float = 2.0  # [px] width added to every blob by the half-resolution chroma (1 chroma px)
    min_fill: float = 0.3  # blob area / rectangle area; the painted cone with its white rings fills ~ 0.56,
    #                       a thin far one is a triangle (0.5) whose +1 px rectangle extent costs another ~ 30 %
    max_ring_gap: float = 0.75  # gap between stacked paint segments / longer segment (white ring 1.5 m / 6 m,
    #                             x 3 margin: second-moment lengths under-estimate tapered segments)
    min_merged_elongation: float = 2.0  # two stacked segments of a pylon: ~ 13 m long, <= 4.8 m wide
    extent_search: float = 3.0  # axis searched beyond each end of a colour group, x its length: the coloured
    #                             part of every design is >= 1/4 of the pylon (banded: 5/9, its top third whole)
    flank_gap_px: float = 2.0  # [px] background probes this far beyond the expected edge (blur, chroma bleed)
    min_contrast_dn: float = 8.0  # [DN] axis vs flank YCbCr distance floor: 4 sigma of 2 DN sensor noise
    contrast_sigmas: float = 4.0  # ... or this many sigma of the flanks' own left-right difference
    max_gap_px: int = 2  # [px] axis samples like the background bridged by the walk (a blurred seam) ...
    max_gap_rel: float = 0.04  # ... or this fraction of the group's length
    max_tilt: float = 25.0  # [deg] axis vs the image projection of the world vertical (attitude known)
    max_pair_tilt: float = 20.0  # [deg] axis difference of the two pylons of a gate (attitude unknown)
    exposure_reference: float = 0.78  # 90th percentile of value of the daylight frames the value floors were
    #                                   measured in (lit sky and surfaces at ~ 200 of 255: a normal exposure)
    min_exposure_gain: float = 0.25  # floors lowered at most 4x (dusk radiance x0.45 with a short exposure: ~0.33)
    min_confidence: float = 0.3  # detections below are dropped (score_blob: elongation, fill, tilt)
    border_px: float = 1.5  # [px] a contour point this close to the image edge is "on the border"
    side_clip_margin: float = 0.12  # fraction of the axis at each end where border contact is an end cut
    pylon_height: float = 25.0  # [m] default pylon height when the course gives none


@dataclass(frozen=True)
class TrackerParams:
    """Frame-to-frame association of pylons and pairing into gates."""

    max_bearing_jump: float = 0.12  # [rad] azimuth change between frames (90 m/s at 10 m lateral: 0.3 rad/s)
    max_size_ratio: float = 2.5  # apparent length ratio between consecutive frames: looming at 30 fps gives
    #                             < 1.2, a partly segmented pylon ~ 2; a far pylon behind a near one >> 2.5
    max_gap_frames: int = 3  # frames a track may miss before it ends
    width_tolerance: float = 0.45  # relative tolerance of the law-of-cosines width against the gate widths
    max_speed: float = 120.0  # [m/s] fastest range change between frames (ground speed; RBAR ~ 100 m/s), as in
    #                          the association's reachability (vision.associate.AssociationParams.max_speed)
    min_pair_frames: int = 4  # frames with both pylons before a gate track can give a passage
    range_sigma_rel: float = 0.1  # relative error of a pylon's range from its angular height (1 px of ~10 px
    #                               at the far end, the blurred top): two pylons of one gate differ in range by
    #                               at most the gate width (triangle inequality) + 3 sigma of the difference


@dataclass(frozen=True)
class TimingParams:
    """Looming fit of a passage (vision.timing)."""

    window: float = 0.8  # [s] bearings used before the pylons leave the image (~70 m at 90 m/s)
    min_frames: int = 5  # fewer fitted frames: no passage
    sigma_bearing_px: float = 1.0  # [px] bearing noise of a pylon centre line, converted with the focal length
    # the crossing may lie at most tau = sqrt(w / a) after the last fitted frame (vision.passages.passage_horizon):
    # in tau a pull at the race's load limit (10 g, the RBAR rules) moves the aircraft 1/2 a tau^2 = w / 2 sideways,
    # so a camera the fit puts between the pylons cannot miss the gate by then (w = 14 m: 0.38 s, ~36 m at 95 m/s)
    max_lateral_accel: float = 10.0 * GRAVITY  # [m/s^2]
    lateral_margin: float = 0.5  # [fraction of half width] |lateral| <= (1 + margin) w/2 to pass between
    max_misfit_ratio: float = 2.0  # a passage fit whose residual RMS exceeds this x the clip's median is
    #                               dropped: variance ratio 4 > F(20, 20) at 99.9 % (3.4), ~20 frames a fit
    ahrs_heading_sigma: float = 0.0175  # [rad] AHRS heading error (1 deg: MEMS AHRS in turns) in the lateral sigma,
    #                                     and the error both bearings of a frame share in the refit (vision.timing)


@dataclass(frozen=True)
class GuideParams:
    """Telemetry-guided detection (vision.guide): the tolerances of the predicted pylon regions.

    Every test compares a measurement with a prediction and allows ``gate_sigmas`` standard deviations of
    their difference: 3.29 = the two-sided 99.9 % point of the normal distribution, so that a true pylon
    fails a test in 1 of 1000 frames (and a track of 20 frames loses none with 98 % probability).
    """

    gate_sigmas: float = 3.29  # two-sided 99.9 % normal quantile
    camera_sigma: float = 0.0105  # [rad] 0.6 deg of camera attitude the AHRS does not see: engine vibration
    #                                (up to 0.3 deg on the mount) and the mount's calibration (0.5 deg),
    #                                in quadrature; the AHRS's own errors come with the prior (sensor specs)
    end_px: float = 2.0  # [px] error of one end (base or top) of a detected pylon: one chroma pixel of 4:2:0
    #                      (where the colour edges are) plus blur
    shortfall: float = 0.1  # fraction of the angular height the whole-pylon walk may miss at an end (its
    #                         completeness, measured on the tuning clip banded-overcast-pinhole: q10 0.91)
    paint_agnostic: bool = False  # where the colour windows give no whole sighting of a predicted pylon, search its
    #                               region for thin objects in contrast whatever their paint (vision.region_contrast).
    #                               Off: measured (docs/vision.md) it finds passages of unseen paints on the stress
    #                               set but times the low-sun clips worse (banded-low_sun-pinhole 6/6 0.99 ms ->
    #                               5/6 3.95 ms RMS)
    min_range: float = 5.0  # [m] nearer pylons are not predicted: they fill the image (passage, cut by the edge)
    recovery: float = 3.0  # [s] the horizontal position is not trusted this long around any instant where
    #                        the filter flagged GPS unreliable (IMM model 2, or a GPS sample refused by the
    #                        innovation gate): before the flag the fault already pulls the estimate, after
    #                        it the filter needs ~ 3 s (15 fixes at 5 Hz) to converge back (measured on the
    #                        seed-4 race: 4 m error 1.5 s after the jammed window)
