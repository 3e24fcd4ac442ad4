"""Pylon detection in one frame: colour segmentation in HSV, morphology, shape filtering.

Short and linear, one image operation per function:

1. :func:`vision.planes.planes_from_yuv` - the half-resolution Y, Cb, Cr planes (the chroma planes of
   4:2:0 are already at half resolution; luma is area-averaged).
2. :func:`candidate_rois` - a quarter-resolution HSV scan with loosened thresholds finds
   the regions worth a look (4x fewer pixels than the half-resolution image);
   :func:`segment_pylon_colours` then segments each region at half resolution with the
   strict paint thresholds (hue window, minimum saturation and value: shading changes
   value, not hue).
3. :func:`pylon_contours` - closing bridges stripe seams and blur fringes, then the
   outer contours of the blobs.
4. :func:`describe_blobs` - rotated rectangle, elongation, fill, taper, border contact.
5. :func:`detect_pylons` - keeps tall, thin, well-filled blobs whose axis is near the
   image of the world vertical (when the attitude is known), and gives each a
   confidence in [0, 1].

The geometry that needs the camera model (azimuths, elevations, the image of the
vertical) lives in :mod:`vision.geometry`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from vision.ends import subpixel_ends
from vision.extent import whole_pylon
from vision.params import ColourRange, DetectorParams
from vision.planes import Planes, exposure_hsv, roi_hsv, scan_hsv


@dataclass(frozen=True)
class Blob:
    """A candidate pylon in full-resolution pixel coordinates."""

    colour: str
    points: np.ndarray  # (n, 2) contour points [px, full resolution]
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 [px]
    centre: np.ndarray  # (2,) rotated-rectangle centre [px]
    axis: np.ndarray  # (2,) unit long-axis direction in the image (sign arbitrary)
    length: float  # long side [px]
    thickness: float  # short side of the rotated rectangle [px]
    fill: float  # blob area / rectangle area
    taper: float  # width near the wider end / width near the narrower end (>= 1)
    wide_end: np.ndarray  # (2,) unit axis direction pointing to the wider end (the base of a pylon)
    touches_border: bool  # some contour point on the image edge
    side_clipped: bool  # the edge cuts the blob along its side (its bearing is biased)
    area: float  # [px^2]
    centre_line: np.ndarray  # (k, 2) midpoints across the blob along its axis [px]: on the pylon's axis
    n_painted: int = -1  # the first n_painted of ``points`` outline the paint found (the rest were added by the
    #                      whole-pylon walk along a fitted taper: not measured edges); -1: all
    pixel: float = 1.0  # [px] size of a segmentation pixel (2 where segmented at the 4:2:0 chroma resolution)
    ends: np.ndarray | None = None  # (2, 2) [px] the two ends along the axis (lower, then higher axis coordinate)
    #                                 at their edges' 50 % points (vision.ends); None: the outline's extremes


@dataclass(frozen=True)
class Detection:
    blob: Blob
    confidence: float  # [0, 1]


def exposure_gain(hsv: np.ndarray, p: DetectorParams) -> float:
    """Illumination of the frame relative to the light the paint's value floors were set in, <= 1.

    Hue and saturation of a surface do not change with its illumination, its value scales with it:
    at dusk (a third of the noon radiance) the paint and the water it must be told from are both
    three times darker.  The frame's 90th percentile of value (the lit sky and bright surfaces)
    measures the illumination times the exposure; the floors are scaled down with it, never up.
    ``hsv``: :func:`vision.planes.exposure_hsv` of the whole frame (also when only regions are scanned)."""
    v90 = float(np.percentile(hsv[..., 2], 90.0)) / 255.0
    return float(np.clip(v90 / p.exposure_reference, p.min_exposure_gain, 1.0))


def _lit(c: ColourRange, gain: float) -> ColourRange:
    return ColourRange(c.hue_lo, c.hue_hi, c.sat_min, c.val_min * gain)


def candidate_rois(
    planes: Planes, colours: list[str], p: DetectorParams, hsv: np.ndarray | None = None, gain: float = 1.0,
    area: tuple[int, int, int, int] | None = None,
) -> dict[str, list[tuple]]:
    """Per paint, full-resolution regions (x0, y0, x1, y1, small) that may hold a pylon: connected
    components of the chroma-resolution mask of the mixed paint, grown by half their size plus a
    margin (so that the stacked segments of one pylon fall in one region), overlapping regions
    merged; ``small`` when the merged components are at most ``p.small_region`` px.  ``hsv``: the
    scan image if already computed (:func:`scan_hsv` of ``area``); ``gain``: :func:`exposure_gain`; ``area``
    (x0, y0, x1, y1, even corners; None: the whole frame): the part of the frame scanned, which the regions
    are clipped to."""
    h, w = planes.shape
    ax0, ay0, ax1, ay1 = (0, 0, w, h) if area is None else area
    hsv = scan_hsv(planes, area) if hsv is None else hsv
    out = {}
    for name in colours:
        mask = _colour_mask(hsv, _lit(p.mixed[name], gain))
        n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        st = stats[1:]
        st = st[st[:, cv2.CC_STAT_AREA] >= p.scan_min_area]
        if len(st) == 0:
            out[name] = []
            continue
        x, y, bw, bh = (2.0 * st[:, k] for k in range(4))  # chroma -> full-resolution pixels
        x, y = x + ax0, y + ay0
        grow = 0.5 * np.maximum(bw, bh) + p.roi_margin
        boxes = np.stack([x - grow, y - grow, x + bw + grow, y + bh + grow], axis=1)
        boxes = 2 * np.round(np.clip(boxes, [ax0, ay0, ax0, ay0], [ax1, ay1, ax1, ay1]) / 2)  # even: chroma px
        comp = np.stack([x, y, x + bw, y + bh], axis=1)
        small = np.maximum(bw, bh) <= p.small_region
        # small (thin, far) and large components are merged among themselves only: a far pylon beside
        # a large region (the canopy's painted edge, a boat's wake) keeps its own region and thresholds
        out[name] = [
            r for sel in (small, ~small) if sel.any() for r in _merge_boxes(boxes[sel].astype(int), comp[sel],
                                                                             p.small_region)
        ]
    return out


def _merge_boxes(boxes: np.ndarray, comps: np.ndarray, small: float) -> list[tuple]:
    """Union of overlapping boxes, repeated until none overlap; each result carries whether the
    components inside span at most ``small`` px."""
    merged = [[*b, *c] for b, c in zip(boxes.tolist(), comps.tolist(), strict=True)]
    changed = True
    while changed and len(merged) > 1:
        changed = False
        out = []
        for b in merged:
            for o in out:
                if b[0] < o[2] and o[0] < b[2] and b[1] < o[3] and o[1] < b[3]:
                    for k, f in ((0, min), (1, min), (2, max), (3, max), (4, min), (5, min), (6, max), (7, max)):
                        o[k] = f(o[k], b[k])
                    changed = True
                    break
            else:
                out.append(b)
        merged = out
    return [
        (int(b[0]), int(b[1]), int(b[2]), int(b[3]), max(b[6] - b[4], b[7] - b[5]) <= small)
        for b in merged
        if b[2] > b[0] and b[3] > b[1]
    ]


def _colour_mask(hsv: np.ndarray, c: ColourRange) -> np.ndarray:
    s, v = int(np.ceil(c.sat_min * 255)), int(np.ceil(c.val_min * 255))
    lo, hi = int(np.floor(c.hue_lo / 2.0)) % 180, int(np.ceil(c.hue_hi / 2.0)) % 180
    if lo <= hi:
        return cv2.inRange(hsv, (lo, s, v), (hi, 255, 255))
    return cv2.inRange(hsv, (lo, s, v), (179, 255, 255)) | cv2.inRange(hsv, (0, s, v), (hi, 255, 255))


def segment_roi(hsv: np.ndarray, c: ColourRange, p: DetectorParams) -> np.ndarray:
    """Paint mask of a region with hysteresis: the strict paint pixels, plus the pixels within
    ``p.grow_px`` of them that pass the test with a lower saturation floor (anti-aliased edges of
    thin pylons mix the paint with the pale horizon sky).  The value floor stays: it is what keeps
    the dark, saturated water out."""
    strict = _colour_mask(hsv, c)
    if p.grow_px <= 0:
        return strict
    loose = _colour_mask(hsv, ColourRange(c.hue_lo - p.scan_hue_margin, c.hue_hi + p.scan_hue_margin,
                                          c.sat_min * p.grow_loosen, c.val_min))
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * p.grow_px + 1, 2 * p.grow_px + 1))
    return strict | (loose & cv2.dilate(strict, k))


def segment_pylon_colours(hsv: np.ndarray, colours: dict[str, ColourRange]) -> dict[str, np.ndarray]:
    """One uint8 mask (0/255) per paint name: hue in the window, saturation and value above the minima."""
    return {name: _colour_mask(hsv, c) for name, c in colours.items()}


def closing_kernel(length: int, direction: np.ndarray | None) -> np.ndarray | None:
    """Structuring element that bridges the white rings of a pylon: a line of ``length`` px along the
    image direction of the world vertical (so that two pylons side by side are never joined), or a
    3x3 ellipse when that direction is unknown."""
    if direction is None:
        return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    if length <= 1:
        return None
    k = np.zeros((length, length), np.uint8)
    c = (length - 1) / 2.0
    d = np.asarray(direction, dtype=float) * c
    cv2.line(k, (int(round(c - d[0])), int(round(c - d[1]))), (int(round(c + d[0])), int(round(c + d[1]))), 1)
    return k


def pylon_contours(mask: np.ndarray, kernel: np.ndarray | None) -> list[np.ndarray]:
    """Outer contours (n, 2) of the blobs after a closing with ``kernel`` (None: no closing)."""
    if kernel is not None:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return [c.reshape(-1, 2) for c in contours]


def describe_blob(
    colour: str, contour: np.ndarray, size: tuple[int, int], p: DetectorParams, area_seg: float | None = None,
    pixel: float = 1.0, n_painted: int = -1,
) -> Blob | None:
    """Shape of one contour, or the points of merged contours, in full-resolution pixels (``pixel``: the
    size of a segmentation pixel there); None if too small.  ``area_seg`` [px^2, full resolution] is the
    painted area when the points are several contours."""
    if area_seg is None:
        area_seg = cv2.contourArea(contour.reshape(-1, 1, 2).astype(np.float32))
    if len(contour) < 3 or max(area_seg, pixel * len(contour) / 2.0) < p.min_area:
        return None
    inv = float(pixel)
    pts = contour.astype(float)
    (cx, cy), (rw, rh), angle = cv2.minAreaRect(contour.reshape(-1, 1, 2).astype(np.float32))
    rw, rh = rw + inv, rh + inv  # pixel extent, not centre-to-centre
    theta = np.radians(angle)
    ax = np.array([np.cos(theta), np.sin(theta)])
    if rh > rw:
        ax = np.array([-np.sin(theta), np.cos(theta)])
        rw, rh = rh, rw
    length, thickness = rw, rh
    if length < p.min_length:
        return None
    centre = np.array([cx, cy])
    rel = pts - centre
    s = rel @ ax
    t = rel @ np.array([-ax[1], ax[0]])
    # width near each end (outer quarter of the axis): the base of a tapered pylon is wider
    s_lo, s_hi = s.min(), s.max()
    span = max(s_hi - s_lo, 1e-9)
    near_lo = s < s_lo + 0.3 * span
    near_hi = s > s_hi - 0.3 * span
    bins = np.clip(((s - s_lo) / span * p.axis_samples).astype(int), 0, p.axis_samples - 1)
    t_min = np.full(p.axis_samples, np.inf)
    t_max = np.full(p.axis_samples, -np.inf)
    np.minimum.at(t_min, bins, t)
    np.maximum.at(t_max, bins, t)
    s_mid = s_lo + (np.arange(p.axis_samples) + 0.5) / p.axis_samples * span
    filled = np.isfinite(t_min)
    width = np.where(filled, t_max - np.where(filled, t_min, 0.0), np.nan)  # empty bins: no width
    ok = _unoccluded_bins(s_mid, width, p.max_width_deviation)
    mid = 0.5 * (t_min[ok] + t_max[ok])
    perp = np.array([-ax[1], ax[0]])
    centre_line = centre + s_mid[ok, None] * ax + mid[:, None] * perp
    w_lo = np.ptp(t[near_lo]) + inv if near_lo.any() else inv
    w_hi = np.ptp(t[near_hi]) + inv if near_hi.any() else inv
    taper = max(w_lo, w_hi) / max(min(w_lo, w_hi), 1e-9)
    wide_end = -ax if w_lo > w_hi else ax
    w_img, h_img = size
    lo_edge = 0.5 * (inv - 1.0) + 0.01  # centre of the first segmentation pixel, full-resolution
    c = pts
    on_edge = (c[:, 0] <= lo_edge) | (c[:, 1] <= lo_edge) | (c[:, 0] >= w_img - 1 - lo_edge) | (
        c[:, 1] >= h_img - 1 - lo_edge
    )
    touches = bool(on_edge.any())
    side = False
    if touches:
        frac = (s[on_edge] - s_lo) / span
        side = bool(np.any((frac > p.side_clip_margin) & (frac < 1.0 - p.side_clip_margin)))
    area = area_seg
    fill = float(area / max(length * thickness, 1e-9))
    x0, y0 = pts.min(axis=0) - 0.5 * inv
    x1, y1 = pts.max(axis=0) + 0.5 * inv
    return Blob(
        colour, pts, (float(x0), float(y0), float(x1), float(y1)), centre, ax, float(length), float(thickness),
        min(fill, 1.0), float(taper), wide_end, touches, side, float(area), centre_line, n_painted, inv,
    )


def _unoccluded_bins(s_mid: np.ndarray, width: np.ndarray, tol: float) -> np.ndarray:
    """Axis bins whose width follows the taper: a line fit of width along the axis, twice, dropping
    bins off by more than ``tol`` (relative).  A canopy strut or the image edge that hides part of
    the pylon's width makes its bins narrower; their midpoints would bias the bearing."""
    ok = np.isfinite(width)
    for _ in range(2):
        if ok.sum() < 3:
            return ok
        x, y = s_mid[ok], width[ok]
        xm, ym = x.mean(), y.mean()
        slope = float(((x - xm) * (y - ym)).sum() / max(((x - xm) ** 2).sum(), 1e-12))  # least-squares line
        model = ym + slope * (s_mid - xm)
        ok = np.isfinite(width) & (np.abs(width - model) <= tol * np.maximum(model, 1e-9))
    return ok


def _ramp(x, lo, hi):
    """0 at lo, 1 at hi, linear in between (hi < lo allowed: a decreasing ramp)."""
    return float(np.clip((x - lo) / (hi - lo), 0.0, 1.0))


def score_blob(blob: Blob, p: DetectorParams, vertical: np.ndarray | None) -> float:
    """Confidence that a blob is a pylon: elongation, fill and (attitude known) tilt from the vertical.

    ``vertical`` is the unit image direction of the world vertical at the blob (from the attitude),
    or None.  A blob cut by the image edge is judged on what is visible: its elongation may be low.
    """
    # length / mean width (robust to the wide base), the width less the blur of the half-resolution chroma
    elong = blob.length / max(blob.area / max(blob.length, 1e-9) - p.chroma_blur_px, 1.0)
    if blob.fill < p.min_fill:
        return 0.0
    if elong < p.min_elongation and not blob.touches_border:
        return 0.0
    conf = 0.5 + 0.5 * _ramp(elong, p.min_elongation, 2.0 * p.min_elongation)
    conf *= 0.6 + 0.4 * _ramp(blob.fill, p.min_fill, 0.75)
    if vertical is not None:
        cos_tilt = abs(float(blob.axis @ vertical))
        tilt = np.degrees(np.arccos(min(cos_tilt, 1.0)))
        if tilt > p.max_tilt:
            return 0.0
        conf *= 1.0 - 0.5 * tilt / p.max_tilt
    return float(conf)


def _components(mask: np.ndarray, kernel, min_area: float, offset=(0, 0), scale: int = 1):
    """Contours of one paint with their moments and area, in full-resolution pixels: a mask pixel
    (i, j) of a region at ``offset`` segmented at 1/``scale`` resolution is at (i + 0.5) scale - 0.5."""
    out = []
    off = np.asarray(offset, dtype=float) + 0.5 * scale - 0.5
    for c in pylon_contours(mask, kernel):
        m = cv2.moments(c.reshape(-1, 1, 2).astype(np.int32))
        area = m["m00"] * scale * scale
        if area < min_area and len(c) * scale < 2 * min_area:
            continue
        if m["m00"] <= 0:  # a 1-px-wide line: moments of its points
            pts = c.astype(float)
            mu = pts.mean(axis=0)
            cov = np.cov(pts.T) + np.eye(2) / 12.0 if len(pts) > 1 else np.eye(2) / 12.0
        else:
            mu = np.array([m["m10"], m["m01"]]) / m["m00"]
            cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / m["m00"] + np.eye(2) / 12.0
        out.append((c * float(scale) + off, mu * scale + off, cov * scale * scale, area, scale))
    return out


def _merge_groups(comps, p: DetectorParams, vertical_at) -> list[list[int]]:
    """Group the painted segments of one pylon (its white rings split it into stacked blobs).

    Two blobs are one pylon when, along the line joining their centres, the gap between
    them is at most ``p.max_ring_gap`` of the longer one's length, the two together are at
    least ``p.min_merged_elongation`` times longer than wide (stacked, not side by side),
    and (attitude known) that line is within ``p.max_tilt`` of the world vertical.  Half-extents
    come from second moments (uniform blob: half-extent = sqrt(3) sigma).
    """
    n = len(comps)
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    if n < 2:
        return [[i] for i in range(n)]
    mu = np.array([c[1] for c in comps])
    cov = np.array([c[2] for c in comps])
    size = 2.0 * np.sqrt(3.0 * np.linalg.eigvalsh(cov)[:, -1])  # long extent of each blob
    d = mu[None, :, :] - mu[:, None, :]
    dist = np.linalg.norm(d, axis=2)
    near = np.triu(dist <= 1.5 * (size[:, None] + size[None, :]) + 2.0, 1)
    ii, jj = np.nonzero(near)
    if ii.size == 0:
        return [[i] for i in range(n)]
    u = d[ii, jj] / np.maximum(dist[ii, jj], 1e-9)[:, None]
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)

    def half(k, e):
        return np.sqrt(3.0 * np.einsum("pi,pij,pj->p", e, cov[k], e))

    a_i, a_j, b_i, b_j = half(ii, u), half(jj, u), half(ii, v), half(jj, v)
    gap = dist[ii, jj] - a_i - a_j
    ok = gap <= p.max_ring_gap * 2.0 * np.maximum(a_i, a_j) + 2.0
    length = dist[ii, jj] + a_i + a_j  # the merged object along the joining line ...
    ok &= length >= p.min_merged_elongation * 2.0 * np.maximum(b_i, b_j)  # ... must be long and thin: stacked
    if vertical_at is not None and ok.any():
        mid = 0.5 * (mu[ii] + mu[jj])
        vert = vertical_at(mid)
        ok &= np.abs(np.sum(u * vert, axis=1)) >= np.cos(np.radians(p.max_tilt))
    for i, j in zip(ii[ok], jj[ok], strict=True):
        parent[root(i)] = root(j)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def scan_areas(regions, shape: tuple[int, int], p: DetectorParams) -> list[tuple[int, int, int, int]]:
    """The parts of a frame (x0, y0, x1, y1; even corners, disjoint) to scan for the search ``regions``
    (n, 4) [px]: each region grown by the segmentation's reach beyond a painted pixel - the closing along
    the vertical (``close_px``), the hysteresis (``grow_px``) and one 4:2:0 chroma pixel - so that a pylon
    inside a region is segmented as in the whole frame; overlapping ones merged."""
    regions = np.asarray(regions, dtype=float).reshape(-1, 4)
    regions = regions[np.all(np.isfinite(regions), axis=1)]
    if len(regions) == 0:
        return []
    h, w = shape
    m = p.close_px + p.grow_px + p.chroma_blur_px
    lo = 2 * np.floor(np.clip(regions[:, :2] - m, 0, [w, h]) / 2)
    hi = 2 * np.ceil(np.clip(regions[:, 2:] + 1.0 + m, 0, [w, h]) / 2)
    boxes = np.concatenate([lo, np.minimum(hi, [w - w % 2, h - h % 2])], axis=1).astype(int)
    return [tuple(b[:4]) for b in _merge_boxes(boxes, boxes, np.inf)]


def detect_blobs(planes: Planes, colours: list[str], p: DetectorParams, vertical_at=None,
                 regions: dict[str, np.ndarray] | None = None, ends: bool = True) -> list[Blob]:
    """All blobs of the requested paints (segments of one pylon merged), in full-resolution pixels.

    A chroma-resolution scan proposes regions.  Large regions are segmented at that resolution
    with the paint's thresholds (a pylon there is tens of pixels: half resolution loses nothing);
    small ones - thin far pylons, whose pixels mix paint and background - at full resolution with
    the mixed-paint thresholds.  ``regions``: per paint, boxes (n, 4) x0 y0 x1 y1 [px] where its pylons
    may be (the telemetry-guided search regions): only there is that paint segmented (:func:`scan_areas`),
    and a colour group outside every box is not extended to a whole pylon; a paint without boxes is not
    looked for.  None: every paint in the whole frame.  The illumination (value floors) is always the
    whole frame's.  ``ends``: the blobs with their sub-pixel ends (:func:`with_ends`); False: without (a caller
    that keeps only some of them adds the ends to those)."""
    size = (planes.shape[1], planes.shape[0])
    if regions is None:
        todo = [(None, colours, None)]
    else:
        todo = [(area, [name], np.asarray(regions[name], float).reshape(-1, 4)) for name in colours
                if name in regions for area in scan_areas(regions[name], planes.shape, p)]
    if not todo:
        return []
    gain = exposure_gain(exposure_hsv(planes), p)
    blobs = []
    for area, names, boxes in todo:
        ax0, ay0 = (0, 0) if area is None else area[:2]
        scan = scan_hsv(planes, area)
        for name, rois in candidate_rois(planes, names, p, scan, gain, area).items():
            for *roi, small in rois:
                vert = None
                if vertical_at is not None:
                    vert = vertical_at(np.array([[0.5 * (roi[0] + roi[2]), 0.5 * (roi[1] + roi[3])]], dtype=float))[0]
                kernel = closing_kernel(p.close_px, vert)
                if small:
                    mask = _colour_mask(roi_hsv(planes, roi), _lit(p.mixed[name], gain))
                    comps = _components(mask, kernel, p.min_area, roi[:2], 1)
                else:
                    x0, y0, x1, y1 = ((v - o) // 2 for v, o in zip(roi, (ax0, ay0, ax0, ay0), strict=True))
                    mask = segment_roi(scan[y0:y1, x0:x1], _lit(p.colours[name], gain), p)
                    comps = _components(mask, kernel, p.min_area, (roi[0], roi[1]), 2)
                blobs.extend(_group_blobs(planes, name, comps, size, p, vertical_at, vert, boxes, blobs))
    blobs = _dedupe(blobs)
    return with_ends(planes, blobs, p) if ends else blobs


def _group_blobs(planes, name, comps, size, p: DetectorParams, vertical_at, vert, boxes=None,
                 found: list[Blob] = ()) -> list[Blob]:
    """The blobs of one region's components: stacked segments merged, each extended to the whole pylon;
    with search ``boxes`` (n, 4), only the groups that reach into one of them.  A group wholly inside (to
    a chroma pixel) a whole pylon already found of its paint (``found``, or an earlier group here) is not
    walked: it is another coloured band of that pylon, which the first walk went through, and its own walk
    would find the same pylon again to be dropped as its duplicate (:func:`_dedupe`); the longest group goes
    first.  Not :func:`_dedupe`'s looser test (more than half of the box inside): a group sticking out of a
    walk that stopped short may reach farther (measured: asymmetric-dusk-fisheye, the tuning clip, median
    angular height 0.131 -> 0.095 and 6/6 -> 0/6 with it)."""
    out: list[Blob] = []
    groups = []
    for group in _merge_groups(comps, p, vertical_at):
        contour = np.concatenate([comps[k][0] for k in group]) if len(group) > 1 else comps[group[0]][0]
        lo, hi = contour.min(axis=0), contour.max(axis=0)
        groups.append((float(np.hypot(*(hi - lo))), group, contour, lo, hi))
    for extent, group, contour, lo, hi in sorted(groups, key=lambda g: -g[0]):
        area = sum(comps[k][3] for k in group)
        if area < p.min_area or extent + comps[group[0]][4] < p.min_length:
            continue  # too small to be a pylon: skip the shape analysis
        if boxes is not None and not np.any((lo[0] <= boxes[:, 2]) & (hi[0] >= boxes[:, 0])
                                            & (lo[1] <= boxes[:, 3]) & (hi[1] >= boxes[:, 1])):
            continue  # in the segmentation's margin only: no pylon of this paint can be there
        tol = p.chroma_blur_px  # a band's edge may stand out of the walked taper line by a chroma pixel
        if any(b.colour == name and b.box[0] - tol <= lo[0] and b.box[1] - tol <= lo[1] and hi[0] <= b.box[2] + tol
               and hi[1] <= b.box[3] + tol for b in (*found, *out)):
            continue  # a band inside a pylon already whole: its walk went through it
        painted = len(contour)
        contour, added = whole_pylon(planes, contour, vert, p)  # white segments, prints, the base
        area += added
        blob = describe_blob(name, contour, size, p, area, comps[group[0]][4], painted)
        if blob is not None:
            out.append(blob)
    return out


def with_ends(planes: Planes, blobs: list[Blob], p: DetectorParams) -> list[Blob]:
    """The blobs with their two ends at their edges' 50 % points (vision.ends, ``Blob.ends``), from the
    outline's extremes along the axis half a pixel out (its pixels' edges).  Nothing before the bearings
    needs them (shape, duplicates, confidence): the detector adds them to the blobs it keeps only."""
    out = []
    for blob in blobs:
        s = (blob.points - blob.centre) @ blob.axis
        ends = subpixel_ends(planes, blob.centre, blob.axis, (s.min() - 0.5, s.max() + 0.5), blob.centre_line, p)
        out.append(replace(blob, ends=ends))
    return out


def _dedupe(blobs: list[Blob]) -> list[Blob]:
    """Where two regions found the same pylon (a small and a large one; two colour groups of one pylon
    both extended over it, vision.extent), keep the longest blob: the most complete."""
    kept: list[Blob] = []
    for b in sorted(blobs, key=lambda b: (-b.length, -b.area)):
        if not any(k.colour == b.colour and _overlap(k.box, b.box) > 0.5 for k in kept):
            kept.append(b)
    return kept


def _overlap(a, b) -> float:
    """Intersection over the smaller box's area."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    return w * h / max(min((a[2] - a[0]) * (a[3] - a[1]), (b[2] - b[0]) * (b[3] - b[1])), 1e-9)


def detect_pylons(
    planes: Planes, colours: list[str], p: DetectorParams, vertical_at=None, min_confidence: float = 0.3
) -> list[Detection]:
    """Pylon detections of one frame.

    ``vertical_at(points (n, 2)) -> (n, 2)`` gives the image direction of the world vertical at
    pixels (from camera model and attitude, vision.geometry), or None when the attitude is unknown.
    """
    blobs = detect_blobs(planes, colours, p, vertical_at, ends=False)
    if not blobs:
        return []
    verticals = vertical_at(np.array([b.centre for b in blobs])) if vertical_at is not None else [None] * len(blobs)
    scored = [(blob, score_blob(blob, p, vert)) for blob, vert in zip(blobs, verticals, strict=True)]
    scored = [(blob, conf) for blob, conf in scored if conf >= p.min_confidence]
    return [Detection(blob, conf) for blob, (_, conf) in zip(with_ends(planes, [b for b, _ in scored], p), scored,
                                                             strict=True)]
