"""The whole pylon from its coloured segments: a walk along the pylon's axis through its white and
printed segments to its base and top.

Real Air Gates are not painted from base to top: white fabric segments, sponsor prints and a dark
skirt separate the coloured ones, and a white-with-bands design has a white base.  A colour mask
finds only the coloured parts; the angular height (hence the range) and the bearing of the pylon
need all of it.  Along the axis of a colour group (the image of the world vertical when the
attitude is known), every pixel of the pylon - whatever its paint - differs from the background on
*both* sides of it (sky, water, shore), while beyond its ends the axis runs through that same
background.  The walk samples the axis and its two flanks in YCbCr and keeps extending while the
axis differs from both flanks by more than the noise of the flanks themselves (their left-right
difference: sensor noise, compression, texture) allows.
"""

from __future__ import annotations

import cv2
import numpy as np

from vision.params import DetectorParams
from vision.planes import Planes


def _line_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares y = a + b (x - mean x): (a, b)."""
    xm, ym = x.sum() / x.size, y.sum() / y.size  # = mean (the same sum, divided)
    dx = x - xm
    b = float((dx * (y - ym)).sum() / max((dx * dx).sum(), 1e-12))
    return float(ym), b


REMAP_COLS = 16384


def _sample(planes: Planes, xy: np.ndarray) -> np.ndarray:
    """YCbCr (..., 3) float at full-resolution points (..., 2), bilinear; chroma from the 4:2:0 planes.  One
    remap call for any number of points (many walks or ends at once): they are laid out as a 2-D map of at most
    REMAP_COLS columns (cv2.remap takes maps of fewer than 32767 rows and columns)."""
    xy = np.asarray(xy)
    shape = xy.shape[:-1]
    n = int(np.prod(shape))
    if n == 0:
        return np.zeros((*shape, 3))
    cols = min(n, REMAP_COLS)
    flat = np.concatenate([xy.reshape(n, 2), np.zeros((-n % cols, 2))]).astype(np.float32).reshape(-1, cols, 2)
    mx, my = flat[..., 0], flat[..., 1]
    y = cv2.remap(planes.y, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    cx, cy = 0.5 * mx - 0.25, 0.5 * my - 0.25  # full-resolution pixel -> chroma pixel centre
    cb = cv2.remap(planes.cb, cx, cy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    cr = cv2.remap(planes.cr, cx, cy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.stack([y.ravel()[:n], cb.ravel()[:n], cr.ravel()[:n]], axis=-1).reshape(*shape, 3).astype(float)


def _reach(on: np.ndarray, max_gap: int) -> int:
    """Samples (from the start, outward) up to the last 'on' one before a run of more than ``max_gap``
    'off' samples."""
    idx = np.flatnonzero(on)
    if idx.size == 0:
        return 0
    gaps = np.diff(idx, prepend=-1) - 1  # off samples before each on sample
    stop = np.flatnonzero(gaps > max_gap)
    if stop.size == 0:
        return int(idx[-1]) + 1
    return int(idx[stop[0] - 1]) + 1 if stop[0] > 0 else 0


def whole_pylon(
    planes: Planes, contour: np.ndarray, down: np.ndarray | None, p: DetectorParams
) -> tuple[np.ndarray, float]:
    """Contour points (n, 2) of a colour group extended along its axis to the pylon's ends, and the
    area added [px^2].  ``down``: the image direction of the world vertical at the group (None: the
    group's own long axis)."""
    pts = contour.astype(float)
    c = pts.sum(axis=0) / len(pts)  # = mean
    if down is None:
        w, v = np.linalg.eigh(np.cov((pts - c).T) if len(pts) > 2 else np.eye(2))
        down = v[:, -1]
    u = np.asarray(down, dtype=float) / max(float(np.linalg.norm(down)), 1e-12)
    n = np.array([-u[1], u[0]])
    s, t = (pts - c) @ u, (pts - c) @ n
    s_lo, s_hi = float(s.min()), float(s.max())
    length = s_hi - s_lo
    if length < p.min_length:
        return contour, 0.0
    bins = np.clip(((s - s_lo) / max(length, 1e-9) * p.axis_samples).astype(int), 0, p.axis_samples - 1)
    t_min = np.full(p.axis_samples, np.inf)
    t_max = np.full(p.axis_samples, -np.inf)
    np.minimum.at(t_min, bins, t)
    np.maximum.at(t_max, bins, t)
    ok = np.isfinite(t_min)
    s_mid = s_lo + (np.arange(p.axis_samples) + 0.5) / p.axis_samples * length
    t_min, t_max, s_mid = t_min[ok], t_max[ok], s_mid[ok]
    w_a, w_b = _line_fit(s_mid, t_max - t_min + 1.0)  # width along the axis: the taper
    m_a, m_b = _line_fit(s_mid, 0.5 * (t_max + t_min))  # the axis itself (within the tilt tolerance)
    w_max = float((t_max - t_min + 1.0).max())
    s_mean = float(s_mid.sum() / s_mid.size)
    # the walk ends at the image edge: no step beyond the image's diagonal can be on the pylon (a design whose
    # coloured part is a sliver of its height asks for a reach of hundreds of lengths)
    reach = min(int(np.ceil(p.extent_search * length)), int(np.ceil(np.hypot(*planes.shape))))
    if reach < 1:
        return contour, 0.0
    # both walks at once (row 0: beyond the low end, outward; row 1: beyond the high end): (2, reach) samples
    ss = np.array([[s_lo], [s_hi]]) + np.array([[-1.0], [1.0]]) * np.arange(1, reach + 1, dtype=float)
    width = np.clip(w_a + w_b * (ss - s_mean), 1.0, w_max)
    axis = c + ss[..., None] * u + (m_a + m_b * (ss - s_mean))[..., None] * n  # (2, reach, 2)
    flank = 0.5 * width + np.maximum(p.flank_gap_px, 0.5 * width)
    across = np.stack([-0.25 * width, 0.0 * width, 0.25 * width, -flank, flank])  # three on the axis, two flanks
    probe_all = axis + across[..., None] * n  # (5, 2, reach, 2)
    vals = _sample(planes, probe_all)
    centre = (vals[0] + vals[1] + vals[2]) / 3.0
    left, right = vals[3], vals[4]
    d_l = _norm(centre - left)
    d_r = _norm(centre - right)
    noise = 1.4826 * np.median(_norm(left - right), axis=-1) / np.sqrt(2.0)  # per flank and walk, robust
    on = np.minimum(d_l, d_r) > np.maximum(p.min_contrast_dn, p.contrast_sigmas * noise)[:, None]
    h_img, w_img = planes.shape
    inside = np.all((probe_all >= 0.0) & (probe_all <= [w_img - 1.0, h_img - 1.0]), axis=(0, 3))
    on &= np.cumprod(inside, axis=1).astype(bool)  # the walk ends at the image edge
    gap = max(p.max_gap_px, int(p.max_gap_rel * length))
    out_pts, added = [pts], 0.0
    for j in range(2):
        k = _reach(on[j], gap)
        if k == 0:
            continue
        ext = axis[j, :k]
        half = 0.5 * width[j, :k, None] * n
        out_pts += [ext - half, ext + half]
        added += float(width[j, :k].sum())
    return np.concatenate(out_pts), added


def _norm(d: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis (as np.linalg.norm's, without its overhead)."""
    return np.sqrt(np.add.reduce(d * d, axis=-1))
