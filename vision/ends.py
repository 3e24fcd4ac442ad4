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
    out = np.empty((2, 2))
    for k, (sign, s_end) in enumerate(((-1.0, s_ends[0]), (1.0, s_ends[1]))):
        t_end = 0.0
        if len(centre_line):
            rel = centre_line - centre
            t_end = float((rel @ perp)[np.argmin(np.abs(rel @ axis - s_end))])
        base = centre + s_end * axis + t_end * perp
        out[k] = base + sign * _edge_offset(planes, base, sign * axis, reach, p) * axis
    return out


def _edge_offset(planes: Planes, end: np.ndarray, out_dir: np.ndarray, reach: float, p: DetectorParams) -> float:
    """Signed move [px] along ``out_dir`` (outward) from ``end`` to the 50 % point; 0 where not measurable."""
    if reach < 2.0 * FLAT:
        return 0.0
    s = np.arange(-reach, reach + 0.5 * STEP, STEP)
    xy = end + np.outer(s, out_dir)
    h, w = planes.shape
    if np.any(xy < 0.0) or np.any(xy[:, 0] > w - 1.0) or np.any(xy[:, 1] > h - 1.0):
        return 0.0  # the profile leaves the image: the end is the image edge's (never measured as whole)
    v = _sample(planes, xy)
    inner = np.median(v[s <= -reach + FLAT], axis=0)
    outer = np.median(v[s >= reach - FLAT], axis=0)
    c = inner - outer
    contrast = float(np.linalg.norm(c))
    if contrast < p.min_contrast_dn:
        return 0.0
    f = (v - outer) @ c / contrast**2  # 1 on the pylon, 0 on the background
    down = np.flatnonzero((f[:-1] >= 0.5) & (f[1:] < 0.5))  # half-way crossings, from inside out
    if down.size == 0:
        return 0.0
    i = int(down[np.argmin(np.abs(s[down]))])  # the one nearest the outline's end (a band's edge is farther in)
    f0, f1 = f[i], f[i + 1]
    return float(s[i] + STEP * (f0 - 0.5) / max(f0 - f1, 1e-12))
