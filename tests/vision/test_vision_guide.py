"""Telemetry-guided detection (vision.guide): the predicted pylons confirm the true ones and reject
impostors with a reason; where GPS is jammed the region grows and still holds the pylons.

Synthetic 640x360 frames drawn through the project's camera model (a 100 deg pinhole tilted 5 deg
down) from a known pose: the aircraft 20 m above the water flying north, level; gate G1 (red) 150 m
ahead, pylons 14 m apart, 25 m tall, tapering from 5 m to 1 m; pale sky, dark water, 2 DN noise.
Impostors are red, tall and thin - shapes the colour detector takes for pylons: a red object on the
bank that does not stand on the water (a roof ridge or a mast on a building, 20-45 m above the water)
and the coloured top third of a pylon alone (the fragment the issue's detector returned: kept as a
part of its pylon, whose range it cannot give, where the position is trusted).
"""

from __future__ import annotations

import cv2
import numpy as np

from vision.camera import Camera, mount_rotation
from vision.course import Course, make_gate
from vision.guide import CONFIRMED, REASONS, PosePrior, trusted_mask
from vision.params import DetectorParams, GuideParams
from vision.planes import planes_from_yuv
from vision.stage import frame_observations

W, H = 640, 360
CAMERA = Camera.from_fov((W, H), 100.0, model="pinhole", rotation=mount_rotation(pitch_deg=-5.0))
POSITION = np.array([0.0, 0.0, -20.0])  # CG, NED
RED = (30, 30, 200)  # BGR, hue 0
COURSE = Course({"G1": make_gate("G1", "red", np.array([[150.0, -7.0], [150.0, 7.0]]), 25.0,
                                 np.array([1.0, 0.0]))}, ((1, "G1"),))


def _project(ned):
    pix, ok = CAMERA.project(np.atleast_2d(ned), POSITION, np.array([1.0, 0.0, 0.0, 0.0]))
    assert ok.all()
    return pix


def _cone(img, north, east, bottom, top, r_bottom, r_top):
    """A vertical cone frustum from height ``bottom`` to ``top`` [m above the water], radii [m]."""
    pts = _project([[north, east - r_bottom, -bottom], [north, east + r_bottom, -bottom],
                    [north, east + r_top, -top], [north, east - r_top, -top]])
    cv2.fillConvexPoly(img, np.round(pts * 16).astype(np.int32), RED, lineType=cv2.LINE_AA, shift=4)


def _frame(impostor=True, fragment=False, beside=False):
    rng = np.random.default_rng(5)
    img = np.empty((H, W, 3), np.uint8)
    horizon = int(round(_project([[10000.0, 0.0, 0.0]])[0, 1]))
    img[:horizon] = (230, 205, 180)
    img[horizon:] = (80, 55, 25)
    for east in (-7.0, 7.0):
        if fragment and east > 0:  # only the coloured top third of the right pylon shows
            _cone(img, 150.0, east, 25.0 * 2 / 3, 25.0, 0.5 + 2.0 * (1 / 3), 0.5)
        else:
            _cone(img, 150.0, east, 0.0, 25.0, 2.5, 0.5)
    if beside:  # a red object 8 m right of the right pylon, 12-24 m above the water: inside its predicted span
        _cone(img, 150.0, 15.0, 12.0, 24.0, 1.0, 1.0)
    if impostor:  # a red mast on a building on the bank, 40 deg to the right, 20 to 45 m above the water
        _cone(img, 100.0, 84.0, 20.0, 45.0, 1.2, 0.8)
    img = np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    cr = cv2.resize(ycc[..., 1], (W // 2, H // 2), interpolation=cv2.INTER_AREA)
    cb = cv2.resize(ycc[..., 2], (W // 2, H // 2), interpolation=cv2.INTER_AREA)
    return planes_from_yuv(ycc[..., 0].copy(), cb, cr, full_range=True)


def _prior(offset=(0.0, 0.0, 0.0), sigma=2.0, trusted=True, sigma_z=1.0):
    """A telemetry pass of two samples around t = 1 s: the position (true + offset) and its covariance."""
    pos = POSITION + np.asarray(offset, float)
    cov = np.diag([sigma**2, sigma**2, sigma_z**2])
    return PosePrior(np.array([0.0, 2.0]), np.stack([pos, pos]), np.stack([cov, cov]), np.array([trusted, trusted]),
                     np.radians([2.0, 2.0]), np.radians([1.0, 1.0])).at(1.0)


def _observe(planes, prior=None):
    guide = (COURSE, prior, GuideParams()) if prior is not None else None
    dets, obs, _, fg = frame_observations(planes, ["red"], CAMERA, (0.0, 0.0, 0.0), 1.0, 0, DetectorParams(), None,
                                          guide)
    return dets, obs, fg


def _pylon_columns():
    return _project([[150.0, -7.0, 0.0], [150.0, 7.0, 0.0]])[:, 0]


def _is_pylon(det):
    x0, _, x1, _ = det.blob.box
    return any(x0 - 2 <= c <= x1 + 2 for c in _pylon_columns())


def test_unguided_detector_takes_the_impostor_for_a_pylon():
    dets, _, fg = _observe(_frame())
    assert fg is None
    assert len(dets) == 3 and sum(_is_pylon(d) for d in dets) == 2  # the mast passes the shape tests


def test_guided_detection_keeps_both_pylons_and_does_not_scan_the_impostor_outside_the_regions():
    dets, obs, fg = _observe(_frame(), _prior())
    assert len(dets) == 2 and all(_is_pylon(d) for d in dets) and len(obs) == 2
    assert fg.rejected == []  # the mast is outside every predicted region: not even scanned
    # the two predicted regions hold the two detections, each pylon in its own
    p = fg.prediction
    assert p.gate_id == ("G1", "G1") and p.trusted
    for d in dets:
        x0, y0, x1, y1 = d.blob.box
        assert any(b[0] <= x0 and b[1] <= y0 and x1 <= b[2] and y1 <= b[3] for b in p.box)
    assert np.all(p.box[:, 2] - p.box[:, 0] < 0.25 * W)  # a region, not the frame


def test_jammed_gps_regions_grow_with_the_covariance_and_still_hold_the_pylons():
    # GPS flagged unreliable, the filter's position 60 m off with the 30 m sigma its GPS offset states give:
    # the regions grow with the covariance (before: the whole frame was scanned) and hold both pylons;
    # the candidates are judged by geometry only
    dets, _, fg = _observe(_frame(), _prior(offset=(-40.0, 45.0, 0.0), sigma=30.0, trusted=False))
    p = fg.prediction
    assert not p.trusted and len(p.box) == 2
    assert np.all((p.box[:, 2] - p.box[:, 0]) * (p.box[:, 3] - p.box[:, 1]) < 0.5 * W * H)  # not the frame
    assert len(dets) == 2 and all(_is_pylon(d) for d in dets)
    # the mast, 40 deg to the right, is outside both regions: not even scanned
    assert fg.rejected == []


def test_jammed_gps_region_is_the_whole_frame_when_the_pylon_may_lie_in_any_direction():
    # a 60 m sigma at 150 m: the pylon lies inside the 3.29-sigma position ellipse, any azimuth possible
    dets, _, fg = _observe(_frame(), _prior(offset=(-40.0, 45.0, 0.0), sigma=60.0, trusted=False))
    assert np.allclose(fg.prediction.box, [-0.5, -0.5, W - 0.5, H - 0.5])
    assert len(dets) == 2 and all(_is_pylon(d) for d in dets)
    assert [why for _, why in fg.rejected] == [REASONS[2]]  # the mast does not stand on the water


def test_the_region_grows_with_the_position_covariance():
    # position 40 m east of the truth: with a 1 m sigma the regions miss the pylons, with the 15 m sigma
    # of a degraded GPS they are wider and hold them
    tight = _observe(_frame(impostor=False), _prior(offset=(0.0, 40.0, 0.0), sigma=1.0))
    wide = _observe(_frame(impostor=False), _prior(offset=(0.0, 40.0, 0.0), sigma=15.0))
    assert len(tight[0]) == 0 and all(w == REASONS[0] for _, w in tight[2].rejected)
    assert len(wide[0]) == 2 and all(_is_pylon(d) for d in wide[0])
    width = lambda fg: fg.prediction.box[:, 2] - fg.prediction.box[:, 0]  # noqa: E731
    assert np.all(width(wide[2]) > 2.0 * width(tight[2]))


def test_a_coloured_fragment_is_kept_as_part_of_its_predicted_pylon_with_its_range_unknown():
    planes = _frame(impostor=False, fragment=True)
    unguided, obs_old, _ = _observe(planes)
    assert len(unguided) == 2 and all(o.full_height for o in obs_old)  # old: a pylon 3x too far
    dets, obs, fg = _observe(planes, _prior())
    # inside the right pylon's predicted span: its azimuth is kept, its range only an upper bound
    assert len(dets) == 2 and fg.partial == 1 and not fg.rejected
    right = max(obs, key=lambda o: o.azimuth)
    assert not right.full_height and min(obs, key=lambda o: o.azimuth).full_height
    # with the position 40 m off (and believed to 1 m) the fragment is nobody's part: rejected
    dets, _, fg = _observe(planes, _prior(offset=(0.0, 40.0, 0.0), sigma=1.0))
    assert not dets


def test_a_part_beside_a_pylon_found_whole_is_not_that_pylon():
    # both pylons whole, and a red object beside the right one inside its predicted span: the old judge
    # confirmed it as a part of the right pylon (a second sighting of it, 3 deg off, that then took the
    # pylon's track: solid-dusk-pinhole G3 lap 2); a pylon is one object, the frame already shows it whole
    planes = _frame(impostor=False, beside=True)
    assert len(_observe(planes)[0]) == 3  # the detector finds the object
    dets, obs, fg = _observe(planes, _prior())
    assert len(dets) == 2 and all(_is_pylon(d) for d in dets) and all(o.full_height for o in obs)
    assert fg.partial == 0 and [why for _, why in fg.rejected] == [REASONS[3]]
    # the fragment alone (the right pylon showing only its top third) is still that pylon's part
    dets, obs, fg = _observe(_frame(impostor=False, fragment=True), _prior())
    assert len(dets) == 2 and fg.partial == 1 and not fg.rejected


def test_confirmed_verdicts_name_the_gate():
    from vision.detect import detect_blobs
    from vision.geometry import View, pylon_bearings
    from vision.guide import judge, predict

    view = View.from_attitude(CAMERA, 0.0, 0.0, 0.0)
    prior = _prior()
    pred = predict(COURSE, prior, view, CAMERA, GuideParams())
    blobs = detect_blobs(_frame(impostor=False), ["red"], DetectorParams(), view.vertical_at)
    verdicts = judge([b.colour for b in blobs], pylon_bearings(blobs, view), [True] * len(blobs), pred,
                     GuideParams(), 2.0 / CAMERA.K[1, 1])
    assert sorted((v.status, v.gate_id, v.index) for v in verdicts) == [(CONFIRMED, "G1", 0), (CONFIRMED, "G1", 1)]


def test_trusted_mask_excludes_the_recovery_time_around_each_flag():
    t = np.arange(0.0, 20.0, 0.5)
    m = trusted_mask(t, np.array([10.0]), 3.0)
    assert np.array_equal(m, np.abs(t - 10.0) > 3.0)
    assert trusted_mask(t, np.zeros(0), 3.0).all()
    m2 = trusted_mask(t, np.array([2.0, 15.0]), 1.0)
    assert np.array_equal(m2, (np.abs(t - 2.0) > 1.0) & (np.abs(t - 15.0) > 1.0))


def test_a_non_finite_prior_sample_leaves_the_frame_unguided():
    pose = PosePrior(np.arange(4.0), np.array([POSITION, [np.nan, 0.0, -20.0], POSITION, POSITION]),
                     np.stack([np.eye(3)] * 4), np.ones(4, bool), np.full(4, 0.03), np.full(4, 0.02))
    assert pose.at(2.5) is not None and pose.at(0.5) is None and pose.at(1.5) is None and pose.at(5.0) is None
    dets, _, fg = _observe(_frame(), None)
    assert fg is None and len(dets) == 3  # what frame_observations does with no prior: the old detector


def test_only_the_search_regions_are_scanned_and_a_frame_without_a_pylon_in_view_not_at_all():
    from vision.detect import detect_blobs
    from vision.geometry import View

    view = View.from_attitude(CAMERA, 0.0, 0.0, 0.0)
    planes = _frame()
    left = _pylon_columns()[0]
    # a region around the left pylon only (the right one is 25 px away): the right pylon and the mast
    # are not looked at
    blobs = detect_blobs(planes, ["red"], DetectorParams(), view.vertical_at,
                         {"red": np.array([[left - 5.0, 0.0, left + 5.0, H - 1.0]])})
    assert len(blobs) == 1 and blobs[0].box[0] - 2 <= left <= blobs[0].box[2] + 2
    assert detect_blobs(planes, ["red"], DetectorParams(), view.vertical_at, {"red": np.zeros((0, 4))}) == []
    # a paint is looked for only in its own pylons' regions: none of red, nothing found
    assert detect_blobs(planes, ["red"], DetectorParams(), view.vertical_at,
                        {"blue": np.array([[0.0, 0.0, W - 1.0, H - 1.0]])}) == []
    # flying north 200 m past the gate: no pylon predicted in view, the frame is not scanned (before, its
    # blobs were all segmented, then rejected as outside the predicted regions)
    dets, _, fg = _observe(planes, _prior(offset=(200.0, 0.0, 0.0)))
    assert len(fg.prediction.azimuth) == 0 and dets == [] and fg.rejected == []


def test_scan_areas_grow_regions_by_the_segmentation_reach_and_merge_overlaps():
    from vision.detect import scan_areas

    p = DetectorParams()
    m = p.close_px + p.grow_px + p.chroma_blur_px
    areas = scan_areas(np.array([[100.0, 50.0, 140.0, 200.0], [130.0, 60.0, 170.0, 210.0],
                                 [400.0, 10.0, 420.0, 30.0], [np.nan] * 4]), (H, W), p)
    assert len(areas) == 2 and all(v % 2 == 0 for a in areas for v in a)
    first = min(areas)
    assert first[0] <= 100 - m and first[1] <= 50 - m and first[2] >= 171 + m and first[3] >= 211 + m
    assert first[0] > 100 - m - 2 and first[2] < 171 + m + 2  # grown by the reach, not more
    # a region reaching past the frame is clipped to it
    assert scan_areas(np.array([[-0.5, -0.5, W - 0.5, H - 0.5]]), (H, W), p) == [(0, 0, W, H)]


def test_the_exposure_sample_equals_the_whole_scan_subsampled():
    from vision.planes import exposure_hsv, scan_hsv

    planes = _frame()
    assert np.array_equal(exposure_hsv(planes), scan_hsv(planes)[::4, ::4])
    assert np.array_equal(scan_hsv(planes, (100, 50, 300, 200)), scan_hsv(planes)[25:100, 50:150])


def _same_blob(a, b):
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert np.array_equal(x, y), name
        else:
            assert x == y, name


def test_a_region_around_each_pylon_finds_exactly_the_whole_frame_detection():
    """Scanning only a search region (colour conversion, segmentation and walk inside its crop) gives the
    whole-frame scan's blob to the last bit: outline, box, axis, taper and sub-pixel ends."""
    from vision.detect import detect_blobs
    from vision.geometry import View

    view = View.from_attitude(CAMERA, 0.0, 0.0, 0.0)
    planes = _frame()
    whole = detect_blobs(planes, ["red"], DetectorParams(), view.vertical_at)
    assert len(whole) == 3  # both pylons and the mast
    for left in _pylon_columns():
        # a region a little wider than the pylon (the search region's azimuth half-width)
        region = detect_blobs(planes, ["red"], DetectorParams(), view.vertical_at,
                              {"red": np.array([[left - 8.0, 0.0, left + 8.0, H - 1.0]])})
        assert len(region) == 1
        match = [b for b in whole if b.box[0] - 2 <= left <= b.box[2] + 2]
        assert len(match) == 1
        _same_blob(region[0], match[0])


def test_sub_pixel_ends_are_added_to_the_kept_blobs_only_and_equal_those_of_the_detector():
    """The stage adds the ends after the duplicates and the confidence test (detect.with_ends): its
    detections carry exactly the ends detect_blobs gives every blob."""
    from vision.detect import detect_blobs, with_ends
    from vision.geometry import View

    view = View.from_attitude(CAMERA, 0.0, 0.0, 0.0)
    planes = _frame()
    bare = detect_blobs(planes, ["red"], DetectorParams(), view.vertical_at, ends=False)
    full = detect_blobs(planes, ["red"], DetectorParams(), view.vertical_at)
    assert bare and all(b.ends is None for b in bare) and all(b.ends is not None for b in full)
    for a, b in zip(with_ends(planes, bare, DetectorParams()), full, strict=True):
        _same_blob(a, b)
    dets, obs, fg = _observe(planes, _prior())
    assert len(dets) == 2
    for d in dets:
        match = [b for b in full if b.box == d.blob.box]
        assert len(match) == 1 and d.blob.ends is not None
        _same_blob(d.blob, match[0])
