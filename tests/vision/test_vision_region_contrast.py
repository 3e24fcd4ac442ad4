"""Paint-agnostic guided candidates (vision.region_contrast): a pylon whose paint the colour windows do not know
(an orange at 20 deg for a red gate, a cyan-blue at 205 deg inside the water's hue for a blue gate) is found
inside its predicted region by its contrast with the local background, and confirmed by the guide's geometry;
a region of background only gives no candidate.

The synthetic scene of tests/vision/test_vision_guide.py (a 100 deg pinhole 20 m above the water, gate G1 150 m
ahead, pylons 25 m tall tapering 5 m to 1 m), its water of hue 208 deg (saturation 0.69) and pale sky.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tests.vision.test_vision_guide import CAMERA, H, W, _prior, _project
from vision.course import Course, make_gate
from vision.geometry import View
from vision.guide import PAINT_AGNOSTIC_PART, REASONS, predict
from vision.params import DetectorParams, GuideParams
from vision.planes import planes_from_yuv
from vision.region_contrast import region_blobs
from vision.stage import frame_observations

AGNOSTIC = GuideParams(paint_agnostic=True)  # off by default (vision.params.GuideParams.paint_agnostic)


def _bgr(hue_deg, sat, val):
    hsv = np.uint8([[[round(hue_deg / 2), round(255 * sat), round(255 * val)]]])
    return tuple(int(v) for v in cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0])


def _course(colour):
    return Course({"G1": make_gate("G1", colour, np.array([[150.0, -7.0], [150.0, 7.0]]), 25.0,
                                   np.array([1.0, 0.0]))}, ((1, "G1"),))


def _frame(paint=None, mast=False):
    rng = np.random.default_rng(7)
    img = np.empty((H, W, 3), np.uint8)
    horizon = int(round(_project([[10000.0, 0.0, 0.0]])[0, 1]))
    img[:horizon] = (230, 205, 180)
    img[horizon:] = (80, 55, 25)  # hue 208, saturation 0.69: the sea
    if paint is not None:
        for east in (-7.0, 7.0):
            pts = _project([[150.0, east - 2.5, 0.0], [150.0, east + 2.5, 0.0], [150.0, east + 0.5, -25.0],
                            [150.0, east - 0.5, -25.0]])
            cv2.fillConvexPoly(img, np.round(pts * 16).astype(np.int32), paint, lineType=cv2.LINE_AA, shift=4)
    if mast:  # a pale grey mast between the pylons' positions, 14 to 24 m above the water: too short for a pylon
        pts = _project([[150.0, -0.6, -14.0], [150.0, 0.6, -14.0], [150.0, 0.6, -24.0], [150.0, -0.6, -24.0]])
        cv2.fillConvexPoly(img, np.round(pts * 16).astype(np.int32), (150, 150, 150), lineType=cv2.LINE_AA, shift=4)
    img = np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    cr = cv2.resize(ycc[..., 1], (W // 2, H // 2), interpolation=cv2.INTER_AREA)
    cb = cv2.resize(ycc[..., 2], (W // 2, H // 2), interpolation=cv2.INTER_AREA)
    return planes_from_yuv(ycc[..., 0].copy(), cb, cr, full_range=True)


def _observe(planes, colour, guided):
    guide = (_course(colour), _prior(), AGNOSTIC) if guided else None
    dets, obs, _, fg = frame_observations(planes, [colour], CAMERA, (0.0, 0.0, 0.0), 1.0, 0, DetectorParams(), None,
                                          guide)
    return dets, obs, fg


@pytest.mark.parametrize("colour, paint", [("red", _bgr(20.0, 0.85, 0.8)),  # orange: outside 346-14 (and 300-18)
                                           ("blue", _bgr(205.0, 0.55, 0.6))])  # cyan-blue: the water's hue
def test_a_pylon_of_an_unseen_hue_is_found_in_its_region_by_contrast(colour, paint):
    planes = _frame(paint)
    assert _observe(planes, colour, guided=False)[0] == []  # the colour windows find nothing of it
    guide = (_course(colour), _prior(), GuideParams())
    assert frame_observations(planes, [colour], CAMERA, (0.0, 0.0, 0.0), 1.0, 0, DetectorParams(), None, guide)[0] == []
    dets, obs, fg = _observe(planes, colour, guided=True)
    columns = _project([[150.0, -7.0, 0.0], [150.0, 7.0, 0.0]])[:, 0]
    assert len(dets) == 2 and all(o.full_height for o in obs)
    for c in columns:  # one whole sighting of each pylon, on its axis
        assert sum(d.blob.box[0] - 2 <= c <= d.blob.box[2] + 2 for d in dets) == 1
    # its angular height gives the predicted range (150 m) within the guide's tolerance
    rng = [25.0 / (o.tan_top - o.tan_base) for o in obs]
    assert np.allclose(rng, 150.0, rtol=0.1)
    assert all(d.blob.colour == colour for d in dets)


def test_a_region_of_background_only_gives_no_candidate():
    planes = _frame(None)
    view = View.from_attitude(CAMERA, 0.0, 0.0, 0.0)
    pred = predict(_course("blue"), _prior(), view, CAMERA, GuideParams())
    assert len(pred.gate_id) == 2 and pred.inside.all()
    assert region_blobs(planes, pred, [0, 1], CAMERA, view, DetectorParams(), GuideParams()) == []
    dets, _, fg = _observe(planes, "blue", guided=True)
    assert dets == [] and fg.rejected == []


def test_a_thin_object_in_contrast_too_short_for_the_range_is_no_pylon():
    # found by its contrast inside the predicted regions (no paint model tells it from a pylon), rejected by the
    # guide's geometry: 10 m tall at the pylons' range (25 m), inside a pylon's span - a part found by contrast
    # alone, which says only that something stands there
    planes = _frame(None, mast=True)
    view = View.from_attitude(CAMERA, 0.0, 0.0, 0.0)
    pred = predict(_course("blue"), _prior(), view, CAMERA, GuideParams())
    assert region_blobs(planes, pred, [0, 1], CAMERA, view, DetectorParams(), GuideParams())  # it is a candidate
    dets, _, fg = _observe(planes, "blue", guided=True)
    assert dets == [] and fg.rejected and {why for _, why in fg.rejected} <= {PAINT_AGNOSTIC_PART, REASONS[1]}
