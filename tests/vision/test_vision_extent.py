"""The detector reports the whole pylon, base to top, whatever its paint (issue 12), and survives dusk.

Synthetic frames: pale sky over dark water (horizon at row 100 of 240), sensor noise 2 DN, one
pylon 160 px tall standing on the water, drawn with the band tables of the three designs the
renderer knows (solid; white with coloured bands; the asymmetric cone with white segments and a
print).  The old colour detector found only the coloured part above the first white segment.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vision.detect import detect_pylons
from vision.params import DetectorParams
from vision.planes import planes_from_yuv

H, W = 240, 320
TOP, BASE = 40, 200  # [px] rows of the pylon's top and base
BLUE = (200, 90, 25)  # BGR: hue 216 deg, the gate blue
WHITE, GREY, DARK = (235, 235, 235), (120, 120, 120), (40, 40, 40)
NINTH = 1.0 / 9.0
DESIGNS = {  # (from, to, paint) over the height from the base; the rest is the fabric
    "solid": ("own", [(0.0, 0.06, DARK), (0.30, 0.36, WHITE), (0.60, 0.66, WHITE), (0.92, 1.0, WHITE)], False),
    "banded": ("white", [(NINTH, 2 * NINTH, BLUE), (4 * NINTH, 5 * NINTH, BLUE), (6 * NINTH, 1.0, BLUE)], False),
    "asymmetric": ("own", [(2 * NINTH, 3 * NINTH, WHITE), (3 * NINTH + 0.02, 4 * NINTH - 0.02, GREY),
                           (6 * NINTH, 7 * NINTH, WHITE)], True),
}


def _frame(design: str, light: float = 1.0, roof: bool = False):
    rng = np.random.default_rng(3)
    img = np.empty((H, W, 3), float)
    img[:100] = (230, 205, 180)  # sky
    img[100:] = (80, 55, 25)  # water: hue 208 deg, darker than the paint
    fabric, bands, asymmetric = DESIGNS[design]
    rows = np.arange(TOP, BASE + 1)
    f = (BASE - rows) / (BASE - TOP)
    width = 24.0 + (6.0 - 24.0) * f
    cols = np.arange(W)[None, :]
    if asymmetric:  # inner edge vertical at x = 170, outer edge inclined
        inside = (cols <= 170) & (cols >= 170 - width[:, None])
    else:
        inside = np.abs(cols - 150.0) <= 0.5 * width[:, None]
    paint = np.tile(np.array(BLUE if fabric == "own" else WHITE, float), (len(rows), 1))
    for lo, hi, colour in bands:
        paint[(f >= lo) & (f < hi)] = colour
    block = img[TOP : BASE + 1]
    block[inside] = np.broadcast_to(paint[:, None, :], block.shape)[inside]
    if roof:  # a red roof on the shore: wide, short
        img[150:170, 240:300] = (30, 30, 200)
    img = np.clip(img * light + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    half = (W // 2, H // 2)
    cr = cv2.resize(ycc[..., 1], half, interpolation=cv2.INTER_AREA)
    cb = cv2.resize(ycc[..., 2], half, interpolation=cv2.INTER_AREA)
    return planes_from_yuv(ycc[..., 0].copy(), cb, cr, full_range=True)


def _down(pixels):
    return np.tile([0.0, 1.0], (len(pixels), 1))


def _detect(planes, colours=("blue",)):
    return detect_pylons(planes, list(colours), DetectorParams(), _down)


@pytest.mark.parametrize("design", sorted(DESIGNS))
def test_one_detection_spans_the_whole_pylon_base_to_top(design):
    dets = _detect(_frame(design))
    assert len(dets) == 1
    x0, y0, x1, y1 = dets[0].blob.box
    true_height = BASE - TOP + 1
    assert y0 <= TOP + 0.04 * true_height and y1 >= BASE - 0.04 * true_height  # base and top within 4 %
    assert y1 - y0 <= 1.05 * true_height  # and not beyond (the walk stops at the sky and the water)


def test_a_pylon_at_dusk_is_found_whole():
    dets = _detect(_frame("asymmetric", light=0.35))  # a third of the daylight radiance: value below the floors
    assert len(dets) == 1
    x0, y0, x1, y1 = dets[0].blob.box
    assert y1 - y0 >= 0.9 * (BASE - TOP + 1)


def test_a_red_roof_is_not_a_pylon():
    assert _detect(_frame("banded", roof=True), ("red",)) == []


def test_the_asymmetric_cones_axis_leans_towards_its_straight_edge_and_a_symmetric_cones_does_not():
    from vision.camera import Camera, mount_rotation
    from vision.geometry import View, pylon_bearings

    # a level pinhole looking at the drawn pylon: its centre line runs from column 158 at the base (24 px
    # wide, inner edge at 170) to 167 at the top (6 px): 9 px over 160 px, d azimuth / d tan(el) = 9 / 160
    view = View.from_attitude(Camera.from_fov((W, H), 60.0, model="pinhole", rotation=mount_rotation(pitch_deg=0.0)),
                              0.0, 0.0, 0.0)
    asym = pylon_bearings([_detect(_frame("asymmetric"))[0].blob], view)[0]
    banded = pylon_bearings([_detect(_frame("banded"))[0].blob], view)[0]
    assert abs(asym.lean - 9.0 / 160.0) < 0.012 and abs(banded.lean) < 0.01


def test_a_banded_pylon_is_walked_from_its_top_and_base_bands_only_not_once_per_band(monkeypatch):
    import vision.detect as detect

    calls = []
    real = detect.whole_pylon

    def counted(planes, contour, down, p):
        calls.append(len(contour))
        return real(planes, contour, down, p)

    monkeypatch.setattr(detect, "whole_pylon", counted)
    dets = _detect(_frame("banded"))
    # three blue bands, three colour groups: the first walk (from the longest, the top band) finds the whole
    # pylon and the middle band, inside it, is not walked again; the base band, wider than the taper walked
    # from the top band, is (before: three walks, two duplicates dropped afterwards)
    assert len(dets) == 1 and len(calls) == 2
    x0, y0, x1, y1 = dets[0].blob.box
    assert y0 <= TOP + 0.04 * (BASE - TOP + 1) and y1 >= BASE - 0.04 * (BASE - TOP + 1)


def test_sampling_more_points_than_a_remap_row_holds():
    """Before: a design whose coloured part is a sliver of its height asked the walk for ~1000 lengths, more
    than the 32767 columns of cv2.remap's one-row map: an internal OpenCV error.  The map is now 2-D; the
    values are those of the one-row maps, chunk by chunk."""
    from vision.extent import _sample
    from vision.planes import Planes

    rng = np.random.default_rng(0)
    chroma = (H // 2, W // 2)
    planes = Planes(rng.integers(0, 255, (H, W), dtype=np.uint8), rng.integers(0, 255, chroma, dtype=np.uint8),
                    rng.integers(0, 255, chroma, dtype=np.uint8), False)
    xy = rng.uniform(0.0, 1.0, (40_001, 2)) * [W - 1, H - 1]
    chunks = np.concatenate([_sample(planes, c) for c in np.array_split(xy, 5)])
    assert np.array_equal(_sample(planes, xy), chunks)


def test_sampling_many_lines_at_once_equals_sampling_them_point_by_point():
    """The walk samples both ends' five probe lines in one call (2-D remap maps): the same values as the
    points one line at a time, for any shape of the point array."""
    from vision.extent import _sample

    planes = _frame("banded")
    rng = np.random.default_rng(1)
    xy = np.stack([rng.uniform(-3.0, W + 2.0, (5, 2, 37)), rng.uniform(-3.0, H + 2.0, (5, 2, 37))], axis=-1)
    many = _sample(planes, xy)
    assert many.shape == (5, 2, 37, 3)
    one_by_one = np.array([_sample(planes, p[None])[0] for p in xy.reshape(-1, 2)]).reshape(5, 2, 37, 3)
    assert np.array_equal(many, one_by_one)
    assert np.array_equal(_sample(planes, xy[0, 0]), many[0, 0])
    assert _sample(planes, np.zeros((0, 2))).shape == (0, 3)
