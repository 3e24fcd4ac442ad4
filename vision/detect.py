"""Pylon detection in one frame: colour segmentation in HSV, morphology, shape filtering.

Short and linear, one image operation per function:

1. :func:`segmentation_image` - half-resolution HSV from the decoded YUV planes
   (the chroma planes of 4:2:0 are already at half resolution; luma is area-averaged).
2. :func:`segment_pylon_colours` - one binary mask per pylon paint (hue window,
   minimum saturation and value: shading changes value, not hue).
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

from dataclasses import dataclass

import cv2
import numpy as np

from vision.params import ColourRange, DetectorParams

# Limited-range (ITU-R BT.601/709 "TV" levels) -> full-range lookup tables.
_Y_LUT = np.clip(np.round((np.arange(256) - 16) * 255.0 / 219.0), 0, 255).astype(np.uint8)
_C_LUT = np.clip(np.round((np.arange(256) - 128) * 255.0 / 224.0 + 128), 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class Blob:
    """A candidate pylon in full-resolution pixel coordinates."""

    colour: str
    points: np.ndarray  # (n, 2) contour points [px, full resolution]
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 [px]
    centre: np.ndarray  # (2,) rotated-rectangle centre [px]
    axis: np.ndarray  # (2,) unit long-axis direction in the image (sign arbitrary)
    length: float  # long side [px]
    thickness: float  # short side [px]
    fill: float  # blob area / rectangle area
    taper: float  # width near the wider end / width near the narrower end (>= 1)
    wide_end: np.ndarray  # (2,) unit axis direction pointing to the wider end (the base of a pylon)
    touches_border: bool  # some contour point on the image edge
    side_clipped: bool  # the edge cuts the blob along its side (its bearing is biased)
    area: float  # [px^2]


@dataclass(frozen=True)
class Detection:
    blob: Blob
    confidence: float  # [0, 1]


def segmentation_image(y: np.ndarray, u: np.ndarray, v: np.ndarray, full_range: bool = False) -> np.ndarray:
    """HSV image (h/2, w/2, 3) uint8 (OpenCV: H in 0-179 = deg/2) from 4:2:0 planes."""
    h2, w2 = u.shape
    y2 = cv2.resize(y, (w2, h2), interpolation=cv2.INTER_AREA)
    if not full_range:
        y2, u, v = cv2.LUT(y2, _Y_LUT), cv2.LUT(u, _C_LUT), cv2.LUT(v, _C_LUT)
    bgr = cv2.cvtColor(cv2.merge([y2, v, u]), cv2.COLOR_YCrCb2BGR)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)


def segmentation_image_bgr(bgr: np.ndarray, scale: float = 0.5) -> np.ndarray:
    """HSV at ``scale`` of a full-resolution BGR image (tests and images drawn with OpenCV)."""
    h, w = bgr.shape[:2]
    small = cv2.resize(bgr, (int(round(w * scale)), int(round(h * scale))), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(small, cv2.COLOR_BGR2HSV)


def _colour_mask(hsv: np.ndarray, c: ColourRange) -> np.ndarray:
    s, v = int(np.ceil(c.sat_min * 255)), int(np.ceil(c.val_min * 255))
    lo, hi = int(np.floor(c.hue_lo / 2.0)) % 180, int(np.ceil(c.hue_hi / 2.0)) % 180
    if lo <= hi:
        return cv2.inRange(hsv, (lo, s, v), (hi, 255, 255))
    return cv2.inRange(hsv, (lo, s, v), (179, 255, 255)) | cv2.inRange(hsv, (0, s, v), (hi, 255, 255))


def segment_pylon_colours(hsv: np.ndarray, colours: dict[str, ColourRange]) -> dict[str, np.ndarray]:
    """One uint8 mask (0/255) per paint name: hue in the window, saturation and value above the minima."""
    return {name: _colour_mask(hsv, c) for name, c in colours.items()}


def pylon_contours(mask: np.ndarray, close_seg: int) -> list[np.ndarray]:
    """Outer contours (n, 2) of the blobs after a closing that bridges stripe seams and blur fringes."""
    if close_seg > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_seg, close_seg))
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return [c.reshape(-1, 2) for c in contours]


def describe_blob(
    colour: str, contour: np.ndarray, seg_size: tuple[int, int], p: DetectorParams, area_seg: float | None = None
) -> Blob | None:
    """Shape of one contour, or the points of merged contours (segmentation pixels), in full-resolution
    pixels; None if too small.  ``area_seg`` is the painted area when the points are several contours."""
    if area_seg is None:
        area_seg = cv2.contourArea(contour.reshape(-1, 1, 2).astype(np.int32))
    if len(contour) < 3 or max(area_seg, len(contour) / 2.0) < p.min_area_seg:
        return None
    inv = 1.0 / p.scale
    pts = (contour.astype(float) + 0.5) * inv - 0.5  # segmentation pixel centres -> full-resolution pixels
    (cx, cy), (rw, rh), angle = cv2.minAreaRect(contour.reshape(-1, 1, 2).astype(np.float32))
    rw, rh = (rw + 1.0) * inv, (rh + 1.0) * inv  # pixel extent, not centre-to-centre
    theta = np.radians(angle)
    ax = np.array([np.cos(theta), np.sin(theta)])
    if rh > rw:
        ax = np.array([-np.sin(theta), np.cos(theta)])
        rw, rh = rh, rw
    length, thickness = rw, rh
    if length < p.min_length:
        return None
    centre = (np.array([cx, cy]) + 0.5) * inv - 0.5
    rel = pts - centre
    s = rel @ ax
    t = rel @ np.array([-ax[1], ax[0]])
    # width near each end (outer quarter of the axis): the base of a tapered pylon is wider
    s_lo, s_hi = s.min(), s.max()
    span = max(s_hi - s_lo, 1e-9)
    near_lo = s < s_lo + 0.3 * span
    near_hi = s > s_hi - 0.3 * span
    w_lo = np.ptp(t[near_lo]) + inv if near_lo.any() else inv
    w_hi = np.ptp(t[near_hi]) + inv if near_hi.any() else inv
    taper = max(w_lo, w_hi) / max(min(w_lo, w_hi), 1e-9)
    wide_end = -ax if w_lo > w_hi else ax
    w_seg, h_seg = seg_size
    c = contour
    on_edge = (c[:, 0] <= 0) | (c[:, 1] <= 0) | (c[:, 0] >= w_seg - 1) | (c[:, 1] >= h_seg - 1)
    touches = bool(on_edge.any())
    side = False
    if touches:
        frac = (s[on_edge] - s_lo) / span
        side = bool(np.any((frac > p.side_clip_margin) & (frac < 1.0 - p.side_clip_margin)))
    area = area_seg * inv * inv
    fill = float(area / max(length * thickness, 1e-9))
    x0, y0 = pts.min(axis=0) - 0.5 * inv
    x1, y1 = pts.max(axis=0) + 0.5 * inv
    return Blob(
        colour, pts, (float(x0), float(y0), float(x1), float(y1)), centre, ax, float(length), float(thickness),
        min(fill, 1.0), float(taper), wide_end, touches, side, float(area),
    )


def _ramp(x, lo, hi):
    """0 at lo, 1 at hi, linear in between (hi < lo allowed: a decreasing ramp)."""
    return float(np.clip((x - lo) / (hi - lo), 0.0, 1.0))


def score_blob(blob: Blob, p: DetectorParams, vertical: np.ndarray | None) -> float:
    """Confidence that a blob is a pylon: elongation, fill and (attitude known) tilt from the vertical.

    ``vertical`` is the unit image direction of the world vertical at the blob (from the attitude),
    or None.  A blob cut by the image edge is judged on what is visible: its elongation may be low.
    """
    elong = blob.length / max(blob.thickness, 1e-9)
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


def _components(mask: np.ndarray, close_seg: int, min_area: int):
    """Contours of one paint with their zeroth and second moments (segmentation pixels)."""
    out = []
    for c in pylon_contours(mask, close_seg):
        m = cv2.moments(c.reshape(-1, 1, 2).astype(np.int32))
        area = m["m00"]
        if area < min_area and len(c) < 2 * min_area:
            continue
        if area <= 0:  # a 1-px-wide line: moments of its points
            pts = c.astype(float)
            mu = pts.mean(axis=0)
            cov = np.cov(pts.T) + np.eye(2) / 12.0 if len(pts) > 1 else np.eye(2) / 12.0
        else:
            mu = np.array([m["m10"] / area, m["m01"] / area])
            cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / area + np.eye(2) / 12.0
        out.append((c, mu, cov))
    return out


def _merge_groups(comps, p: DetectorParams, vertical_at) -> list[list[int]]:
    """Group the painted segments of one pylon (its white rings split it into stacked blobs).

    Two blobs are one pylon when, along the line joining their centres, the gap between
    them is at most ``p.max_ring_gap`` of the longer one's length, their widths across that
    line agree within ``p.max_width_ratio``, and (attitude known) that line is within
    ``p.max_tilt`` of the world vertical.  Half-extents come from second moments
    (uniform blob: half-extent = sqrt(3) sigma).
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
    ok = gap <= p.max_ring_gap * 2.0 * np.maximum(a_i, a_j) + 1.0
    ratio = np.maximum(b_i, b_j) / np.maximum(np.minimum(b_i, b_j), 1e-9)
    ok &= ratio <= p.max_width_ratio
    ok &= np.minimum(b_i, b_j) <= 1.5 * np.minimum(a_i, a_j) + 1.0  # stacked, not side by side
    if vertical_at is not None and ok.any():
        mid = 0.5 * (mu[ii] + mu[jj])
        vert = vertical_at((mid + 0.5) / p.scale - 0.5)
        ok &= np.abs(np.sum(u * vert, axis=1)) >= np.cos(np.radians(p.max_tilt))
    for i, j in zip(ii[ok], jj[ok], strict=True):
        parent[root(i)] = root(j)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def detect_blobs(hsv: np.ndarray, colours: list[str], p: DetectorParams, vertical_at=None) -> list[Blob]:
    """All blobs of the requested paints (segments of one pylon merged), in full-resolution pixels."""
    masks = segment_pylon_colours(hsv, {c: p.colours[c] for c in colours})
    seg_size = (hsv.shape[1], hsv.shape[0])
    blobs = []
    for name, mask in masks.items():
        comps = _components(mask, p.close_seg, p.min_area_seg)
        for group in _merge_groups(comps, p, vertical_at):
            contour = np.concatenate([comps[k][0] for k in group]) if len(group) > 1 else comps[group[0]][0]
            area = sum(cv2.contourArea(comps[k][0].reshape(-1, 1, 2).astype(np.int32)) for k in group)
            blob = describe_blob(name, contour, seg_size, p, area)
            if blob is not None:
                blobs.append(blob)
    return blobs


def detect_pylons(
    hsv: np.ndarray, colours: list[str], p: DetectorParams, vertical_at=None, min_confidence: float = 0.3
) -> list[Detection]:
    """Pylon detections of one frame.

    ``vertical_at(points (n, 2)) -> (n, 2)`` gives the image direction of the world vertical at
    pixels (from camera model and attitude, vision.geometry), or None when the attitude is unknown.
    """
    blobs = detect_blobs(hsv, colours, p, vertical_at)
    if not blobs:
        return []
    verticals = vertical_at(np.array([b.centre for b in blobs])) if vertical_at is not None else [None] * len(blobs)
    out = []
    for blob, vert in zip(blobs, verticals, strict=True):
        conf = score_blob(blob, p, vert)
        if conf >= min_confidence:
            out.append(Detection(blob, conf))
    return out
