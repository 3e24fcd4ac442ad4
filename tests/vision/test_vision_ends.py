"""A pylon's ends to a fraction of a pixel (vision/ends.py): the 50 % points of its edges, not the outline.

Synthetic frames: pale sky over dark water, one blue pylon whose top and base edges fall at fractions of a
pixel (each row painted with its covered share, as a sensor integrates), a Gaussian lens blur, sensor noise,
then 4:2:0 chroma.  The outline of the segmented blob overshoots both ends outward (the threshold sits in
the blur's tail); the old detector's ends were the outline's extremes half a pixel out.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vision.detect import detect_pylons
from vision.ends import subpixel_ends
from vision.params import DetectorParams
from vision.planes import planes_from_yuv

H, W = 240, 320
BLUE = np.array([200.0, 90.0, 25.0])  # BGR, the gate blue
SKY, WATER = np.array([230.0, 205.0, 180.0]), np.array([80.0, 55.0, 25.0])


def _frame(top: float, base: float, blur: float, seed: int = 3):
    """Edges at rows ``top`` and ``base`` [px; pixel i covers i - 0.5 .. i + 0.5], a 20 -> 6 px taper."""
    rng = np.random.default_rng(seed)
    img = np.empty((H, W, 3))
    img[:100], img[100:] = SKY, WATER
    rows = np.arange(H, dtype=float)
    cover = np.clip(np.minimum(rows + 0.5, base) - np.maximum(rows - 0.5, top), 0.0, 1.0)  # share of each row
    f = np.clip((base - rows) / (base - top), 0.0, 1.0)
    half = 0.5 * (20.0 + (6.0 - 20.0) * f)
    cols = np.arange(W, dtype=float)[None, :]
    inside = np.clip(half[:, None] + 0.5 - np.abs(cols - 150.0), 0.0, 1.0) * cover[:, None]
    img = img * (1.0 - inside[..., None]) + BLUE * inside[..., None]
    img = cv2.GaussianBlur(img, (0, 0), blur)
    img = np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    size = (W // 2, H // 2)
    cr = cv2.resize(ycc[..., 1], size, interpolation=cv2.INTER_AREA)
    cb = cv2.resize(ycc[..., 2], size, interpolation=cv2.INTER_AREA)
    return planes_from_yuv(ycc[..., 0].copy(), cb, cr, full_range=True)


def _down(pixels):
    return np.tile([0.0, 1.0], (len(pixels), 1))


@pytest.mark.parametrize("top, base, blur", [(40.3, 200.6, 0.8), (61.9, 150.2, 1.2), (30.5, 220.0, 0.5)])
def test_the_detected_ends_are_the_edges_to_a_third_of_a_pixel_where_the_outline_overshoots(top, base, blur):
    planes = _frame(top, base, blur)
    dets = detect_pylons(planes, ["blue"], DetectorParams(), _down)
    assert len(dets) == 1
    blob = dets[0].blob
    ends_y = np.sort(blob.ends[:, 1])
    assert abs(ends_y[0] - top) < 0.3 and abs(ends_y[1] - base) < 0.3
    s = (blob.points - blob.centre) @ blob.axis  # the old ends: the outline's extremes half a pixel out
    old = np.sort((blob.centre + np.outer([s.min() - 0.5, s.max() + 0.5], blob.axis))[:, 1])
    assert np.abs(old - [top, base]).max() > 2.0 * np.abs(ends_y - [top, base]).max()


def test_an_end_without_contrast_or_room_stays_where_the_outline_put_it():
    p = DetectorParams()
    flat = planes_from_yuv(np.full((H, W), 120, np.uint8), np.full((H // 2, W // 2), 128, np.uint8),
                           np.full((H // 2, W // 2), 128, np.uint8), full_range=True)
    ends = subpixel_ends(flat, np.array([150.0, 120.0]), np.array([0.0, 1.0]), (-50.0, 50.0), np.zeros((0, 2)), p)
    assert np.allclose(ends, [[150.0, 70.0], [150.0, 170.0]])  # a uniform frame: no edge to find
    planes = _frame(40.3, 200.6, 0.8)
    short = subpixel_ends(planes, np.array([150.0, 120.0]), np.array([0.0, 1.0]), (-3.0, 3.0), np.zeros((0, 2)), p)
    assert np.allclose(short, [[150.0, 117.0], [150.0, 123.0]])  # 6 px long: no room for a profile
