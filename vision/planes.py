"""A decoded frame's colour planes and their HSV views (full-resolution luma, 4:2:0 chroma).

Limited-range (TV levels) video is expanded to full range before the colour conversion.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# Limited-range (ITU-R BT.601/709 "TV" levels) -> full-range lookup tables.
_Y_LUT = np.clip(np.round((np.arange(256) - 16) * 255.0 / 219.0), 0, 255).astype(np.uint8)
_C_LUT = np.clip(np.round((np.arange(256) - 128) * 255.0 / 224.0 + 128), 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class Planes:
    """One frame's full-resolution luma and its chroma planes (4:2:0: half resolution), uint8."""

    y: np.ndarray  # (h, w)
    cb: np.ndarray  # (h/2, w/2)
    cr: np.ndarray
    full_range: bool

    @property
    def shape(self) -> tuple[int, int]:
        return self.y.shape


def planes_from_yuv(y: np.ndarray, u: np.ndarray, v: np.ndarray, full_range: bool = False) -> Planes:
    """Planes of a decoded 4:2:0 frame (no copy)."""
    return Planes(y, u, v, full_range)


def _hsv(y, cb, cr, full_range):
    if not full_range:
        y, cb, cr = cv2.LUT(y, _Y_LUT), cv2.LUT(cb, _C_LUT), cv2.LUT(cr, _C_LUT)
    bgr = cv2.cvtColor(cv2.merge([y, cr, cb]), cv2.COLOR_YCrCb2BGR)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)


def scan_hsv(planes: Planes, area: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """HSV (OpenCV: H in 0-179 = deg/2) at the chroma resolution: luma area-averaged to it.  ``area``
    (x0, y0, x1, y1; even full-resolution corners): that part of the frame only (a search region)."""
    h2, w2 = planes.cb.shape
    x0, y0, x1, y1 = (0, 0, 2 * w2, 2 * h2) if area is None else (int(v) for v in area)
    cb = planes.cb[y0 // 2 : y1 // 2, x0 // 2 : x1 // 2]
    cr = planes.cr[y0 // 2 : y1 // 2, x0 // 2 : x1 // 2]
    y2 = cv2.resize(planes.y[y0 : y0 + 2 * cb.shape[0], x0 : x0 + 2 * cb.shape[1]], (cb.shape[1], cb.shape[0]),
                    interpolation=cv2.INTER_AREA)
    return _hsv(y2, cb, cr, planes.full_range)


def exposure_hsv(planes: Planes, step: int = 4) -> np.ndarray:
    """Every ``step``-th pixel of :func:`scan_hsv` in each direction, without converting the rest: the
    whole frame's illumination when only search regions are scanned.  Only the two luma rows under each
    kept chroma row are averaged (INTER_AREA at a factor of 2 averages aligned 2x2 blocks: the same values)."""
    cb, cr = planes.cb[::step, ::step], planes.cr[::step, ::step]
    rows = (2 * step * np.arange(cb.shape[0])[:, None] + np.arange(2)).ravel()
    y = planes.y[rows, : 2 * planes.cb.shape[1]]
    y2 = cv2.resize(y, (y.shape[1] // 2, y.shape[0] // 2), interpolation=cv2.INTER_AREA)[:, ::step]
    return _hsv(np.ascontiguousarray(y2), np.ascontiguousarray(cb), np.ascontiguousarray(cr), planes.full_range)


def roi_hsv(planes: Planes, roi: tuple[int, int, int, int]) -> np.ndarray:
    """HSV of a full-resolution region (x0, y0, x1, y1; even corners): full luma, chroma upsampled."""
    x0, y0, x1, y1 = roi
    y = planes.y[y0:y1, x0:x1]
    size = (x1 - x0, y1 - y0)
    cb = cv2.resize(planes.cb[y0 // 2 : y1 // 2, x0 // 2 : x1 // 2], size, interpolation=cv2.INTER_LINEAR)
    cr = cv2.resize(planes.cr[y0 // 2 : y1 // 2, x0 // 2 : x1 // 2], size, interpolation=cv2.INTER_LINEAR)
    return _hsv(y, cb, cr, planes.full_range)
