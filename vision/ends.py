"""A pylon's two ends along its image axis to a fraction of a pixel: the 50 % point of the edge profile.

The outline of a segmented blob reaches as far as a pixel still differs from the background by the
segmentation's threshold (vision.detect) or by the whole-pylon walk's few sigma of noise (vision.extent).
At an end the image goes from the pylon's colour to the background's over the blur of the optics, the
sensor's area sampling and, for colour, the 4:2:0 chroma (one chroma pixel = 2 px): a low threshold sits
in the blur's outer tail, so the outline overshoots the true edge outward at both ends, whatever the range
(measured on the tuning clips, bench/bench_bearing_noise.py: base 1.4-1.7 px, top 0.7-1.6 px, the same
from 60 px to 700 px long pylons: a range bias of the bearings, docs/estimation.md "Pylon bearings").

For any blur symmetric about the edge (a lens' PSF, box sampling, the chroma's bilinear upsampling), the
edge is where the profile is half-way between the two sides' values.  Along the axis through the end
this module samples the frame (luma and chroma, bilinear) every ``STEP`` px from ``REACH`` px inside to
``REACH`` px outside the outline's end, takes the pylon's value as the median of the inner ``FLAT`` px
and the background's as the median of the outer ``FLAT`` px, projects each sample on their difference
(a scalar 1 -> 0 from inside out) and finds its first 0.5 crossing.  Where the two sides differ by less
than the detector's contrast floor (``DetectorParams.min_contrast_dn``; a white top against a bright sky)
or the pylon is too short to hold the profile, the outline's end stays.
"""

from __future__ import annotations

import numpy as np

from vision.extent import _sample
from vision.params import DetectorParams
from vision.planes import Planes

STEP = 0.25  # [px] profile sampling along the axis
REACH = 5.0  # [px] the profile from this far inside to this far outside the outline's end: the blur (chroma:
#              +-2 px for a 1-px edge after 2 x bilinear upsampling) and 1 px of the outline's overshoot each side
FLAT = 2.0  # [px] the innermost / outermost part of the profile: the pylon's and the background's values


def subpixel_ends(planes: Planes, centre: np.ndarray, axis: np.ndarray, s_ends: tuple[float, float],
                  centre_line: np.ndarray, p: DetectorParams) -> np.ndarray:
    """(2, 2) pixels of the blob's two ends: at ``s_ends`` (lower, higher; along ``axis`` from ``centre``),
    each moved along the axis to its edge's 50 % point (module docstring), on the centre line's across
    position nearest that end."""
    axis = np.asarray(axis, dtype=float)
    perp = np.array([-axis[1], axis[0]])
    length = s_ends[1] - s_ends[0]
    reach = min(REACH, 0.25 * length)  # the inner samples stay on the pylon's own half
    signs = np.array([-1.0, 1.0])
    bases = np.empty((2, 2))
    for k, s_end in enumerate(s_ends):
        t_end = 0.0
        if len(centre_line):
            rel = centre_line - centre
            t_end = float((rel @ perp)[np.argmin(np.abs(rel @ axis - s_end))])
        bases[k] = centre + s_end * axis + t_end * perp
    offsets = _edge_offsets(planes, bases, signs[:, None] * axis, reach, p)
    return bases + (signs * offsets)[:, None] * axis


def _edge_offsets(planes: Planes, ends: np.ndarray, out_dirs: np.ndarray, reach: float,
                  p: DetectorParams) -> np.ndarray:
    """Signed moves (2,) [px] along ``out_dirs`` (2, 2; outward) from ``ends`` (2, 2) to their 50 % points; 0
    where not measurable.  Both profiles are sampled in one call."""
    out = np.zeros(2)
    if reach < 2.0 * FLAT:
        return out
    s = np.arange(-reach, reach + 0.5 * STEP, STEP)
    xy = ends[:, None, :] + s[None, :, None] * out_dirs[:, None, :]  # (2, S, 2)
    h, w = planes.shape
    inside = ~(np.any(xy < 0.0, axis=(1, 2)) | np.any(xy[..., 0] > w - 1.0, axis=1)
               | np.any(xy[..., 1] > h - 1.0, axis=1))
    if not inside.any():
        return out  # a profile that leaves the image: that end is the image edge's (never measured as whole)
    v = _sample(planes, xy)  # (2, S, 3)
    inner = np.median(v[:, s <= -reach + FLAT], axis=1)
    outer = np.median(v[:, s >= reach - FLAT], axis=1)
    for k in np.flatnonzero(inside):
        c = inner[k] - outer[k]
        contrast = float(np.linalg.norm(c))
        if contrast < p.min_contrast_dn:
            continue
        f = (v[k] - outer[k]) @ c / contrast**2  # 1 on the pylon, 0 on the background
        down = np.flatnonzero((f[:-1] >= 0.5) & (f[1:] < 0.5))  # half-way crossings, from inside out
        if down.size == 0:
            continue
        i = int(down[np.argmin(np.abs(s[down]))])  # the one nearest the outline's end (a band's edge is farther in)
        f0, f1 = f[i], f[i + 1]
        out[k] = float(s[i] + STEP * (f0 - 0.5) / max(f0 - f1, 1e-12))
    return out
