"""Every tunable of the vision stage, in one place, with units and the reason for its value.

The values follow from colour physics and the geometry of the course, not from a fit
to the test fixtures:

* Paint hues: a saturated red pylon sits at hue 0 deg, a blue one near 220-230 deg.
  Shading (sun/shadow) changes value and, a little, saturation, never hue, which is
  why segmentation is done in HSV.  The hue windows are +-20 deg around each paint,
  wider than the hue shift of H.264 4:2:0 chroma at edges and of JPEG-like noise,
  narrower than the gap to the next paint (orange roofs ~ 20-30 deg, sky/water blue
  are desaturated: haze mixes them with white).
* Size: a pylon of height H = 25 m and base diameter ~ 2.5-4 m is 6-10 times taller
  than wide; a 20 px tall pylon is 2-3 px wide at full resolution and 1-2 px at the
  half resolution where segmentation runs, so nothing smaller than 2 px of area can be
  told from noise.
* Range consistency: two pylons at horizontal distances d1, d2 and azimuth
  separation dbeta are a gate only if the law of cosines gives a width within the
  track's widths (RBAR gates are 12-15 m).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class ColourRange:
    """A paint in HSV: hue window [deg, 0-360, may wrap through 0], minimum saturation and value [0-1]."""

    hue_lo: float
    hue_hi: float
    sat_min: float
    val_min: float


def _default_colours() -> dict[str, ColourRange]:
    return {
        "red": ColourRange(340.0, 20.0, 0.45, 0.25),
        "blue": ColourRange(200.0, 250.0, 0.50, 0.20),
    }


@dataclass(frozen=True)
class DetectorParams:
    """Pylon detector parameters (units in the comments).

    Segmentation runs on a half-resolution image (``scale`` = 0.5), which is where
    the 4:2:0 chroma of H.264 lives anyway; lengths in pixels below are full-resolution
    pixels unless named ``*_seg``.
    """

    colours: dict[str, ColourRange] = field(default_factory=_default_colours)
    scale: float = 0.5  # segmentation image / full image (chroma resolution of 4:2:0)
    close_seg: int = 3  # [seg px] closing kernel: bridges 1-2 px gaps (stripes seams, blur edges)
    min_area_seg: int = 3  # [seg px^2] smallest blob worth a look (a 20 px pylon covers ~ 10-20)
    min_length: float = 12.0  # [px] shortest pylon (long axis) reported
    min_elongation: float = 2.5  # long/short axis of the blob's rotated rectangle; pylons are 6-10
    min_fill: float = 0.45  # blob area / rotated-rectangle area; a taper cone fills ~ 0.6-0.8
    max_ring_gap: float = 0.5  # gap between stacked paint segments / longer segment (white ring 1.5 m / 6 m)
    max_width_ratio: float = 2.5  # width ratio of two stacked segments of one tapered pylon (base 5 m, top 1 m)
    max_tilt: float = 25.0  # [deg] axis vs the image projection of the world vertical (attitude known)
    max_pair_tilt: float = 20.0  # [deg] axis difference of the two pylons of a gate (attitude unknown)
    border_px: float = 1.5  # [px] a contour point this close to the image edge is "on the border"
    side_clip_margin: float = 0.12  # fraction of the axis at each end where border contact is an end cut
    pylon_height: float = 25.0  # [m] default pylon height when the course gives none
    paint_from: float = 0.06  # painted (coloured) part of the pylon, fraction of its height: above the dark
    paint_to: float = 0.92  #   anchoring skirt and below the white top (RBAR air gate look, vision.scene)


@dataclass(frozen=True)
class TrackerParams:
    """Frame-to-frame association of pylons and pairing into gates."""

    max_bearing_jump: float = 0.12  # [rad] azimuth change between frames (90 m/s at 10 m lateral: 0.3 rad/s)
    max_size_ratio: float = 1.6  # apparent length ratio between consecutive frames (looming at 30 fps, 20 m)
    max_gap_frames: int = 3  # frames a track may miss before it ends
    width_tolerance: float = 0.45  # relative tolerance of the law-of-cosines width against the gate widths
    min_pair_frames: int = 4  # frames with both pylons before a gate track can give a passage


@dataclass(frozen=True)
class TimingParams:
    """Looming fit of a passage (vision.timing)."""

    window: float = 0.8  # [s] bearings used before the pylons leave the image (~70 m at 90 m/s)
    min_frames: int = 5  # fewer fitted frames: no passage
    sigma_bearing_px: float = 1.0  # [px] bearing noise of a pylon centre line, converted with the focal length
    max_extrapolation: float = 0.25  # [s] crossing at most this long after the last fitted frame
    max_exit_range: float = 30.0  # [m] the pylons must leave the image closer than this to be a passage
    lateral_margin: float = 0.5  # [fraction of half width] |lateral| <= (1 + margin) w/2 to pass between
