"""The video fixtures (tests/fixtures/README.md) decode as their sidecar says, and their truth holds."""

import json
from pathlib import Path

import av
import cv2
import numpy as np
import pandas as pd
import pytest

from pipeline.sim.cockpit.video import frame_times
from vision.camera import Camera

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"
CLIPS = ("g1_g2", "knife_edge_g3", "high_g_turn", "no_gate")


def _meta(name):
    return json.loads((FIXTURES / f"{name}.json").read_text())


def _truth(name):
    return pd.read_csv(FIXTURES / f"{name}_truth.csv", dtype={"gate_id": str})


@pytest.fixture(scope="module")
def passages():
    return pd.read_csv(FIXTURES / "race" / "passages.csv", dtype={"gate_id": str})


@pytest.mark.parametrize("name", CLIPS)
def test_fixture_decodes_with_pyav_at_k_over_fps(name):
    meta = _meta(name)
    path = FIXTURES / f"{name}.mp4"
    assert path.stat().st_size <= 2_000_000 and meta["width"] <= 640 and meta["height"] <= 360
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        assert (stream.codec_context.name, stream.codec_context.pix_fmt) == ("h264", "yuv420p")
        assert (stream.codec_context.width, stream.codec_context.height) == (meta["width"], meta["height"])
    np.testing.assert_allclose(frame_times(path), np.arange(meta["frames"]) / meta["fps"], atol=1e-6)


@pytest.mark.parametrize("name", CLIPS)
def test_fixture_decodes_with_opencv_same_count_and_times(name):
    meta = _meta(name)
    cap = cv2.VideoCapture(str(FIXTURES / f"{name}.mp4"))
    assert cap.isOpened()
    stamps, shape = [], None
    while True:
        ok, image = cap.read()
        if not ok:
            break
        shape = image.shape
        stamps.append(cap.get(cv2.CAP_PROP_POS_MSEC) / 1000)
    assert shape == (meta["height"], meta["width"], 3)
    np.testing.assert_allclose(stamps, np.arange(meta["frames"]) / meta["fps"], atol=1e-3)


@pytest.mark.parametrize("name", CLIPS)
def test_fixture_truth_is_on_the_sidecar_clock_and_inside_the_image(name):
    meta, truth = _meta(name), _truth(name)
    assert Camera.from_dict(meta["camera"]).size == (meta["width"], meta["height"])
    assert meta["video_offset"] == -meta["start"]
    if truth.empty:
        return
    assert truth["frame"].between(0, meta["frames"] - 1).all()
    np.testing.assert_allclose(truth["pts"], truth["frame"] / meta["fps"], atol=1e-6)
    np.testing.assert_allclose(truth["time"], truth["pts"] - meta["video_offset"], atol=1e-6)
    assert (truth["x0"] >= -0.5).all() and (truth["x1"] <= meta["width"] - 0.5).all()
    assert (truth["y0"] >= -0.5).all() and (truth["y1"] <= meta["height"] - 0.5).all()
    assert ((truth["x1"] > truth["x0"]) & (truth["y1"] > truth["y0"])).all()
    assert truth["visible"].between(0.0, 1.0).all()


def test_g1_g2_fixture_pylons_leave_the_image_on_both_sides(passages):
    meta, truth = _meta("g1_g2"), _truth("g1_g2")
    right_edge = meta["width"] - 0.5
    for gate in ("G1", "G2"):
        t_pass = passages.loc[(passages.lap == 1) & (passages.gate_id == gate), "time"].item()
        assert meta["start"] < t_pass < meta["end"]
        rows = truth[truth.gate_id == gate]
        sides = {i: (g["x0"].min() == -0.5, g["x1"].max() == right_edge) for i, g in rows.groupby("index")}
        assert sorted(sides.values()) == [(False, True), (True, False)]  # one exits left, the other right
        # a pylon 7 m +- 3 m to the side (2.5 m radius) leaves the 110 deg field ~(7 + 3 + 2.5) / tan(45 deg)
        # = 12.5 m (10 deg of crab) before the gate line: 0.14 s at 90 m/s; and never after it
        last = rows["time"].max()
        assert t_pass - 0.3 < last <= t_pass + 0.05


def test_no_gate_fixture_has_no_passage_and_no_near_pylon(passages):
    meta, truth = _meta("no_gate"), _truth("no_gate")
    assert not passages["time"].between(meta["start"], meta["end"]).any()
    assert truth.empty or truth["distance"].min() > 150.0


@pytest.mark.parametrize("name", CLIPS)
def test_fixture_calibration_and_poses_reproduce_the_truth_boxes(name):
    # the sidecar's camera and the per-frame poses are what the renderer used: the mid-height
    # point of each pylon's axis, projected with them, falls inside its truth box
    from pipeline.io.track import load_track
    from pipeline.sim.clip import pylons_of_track

    meta, truth = _meta(name), _truth(name)
    poses = pd.read_csv(FIXTURES / f"{name}_poses.csv")
    assert len(poses) == meta["frames"]
    np.testing.assert_allclose(poses["time"], poses["pts"] - meta["video_offset"], atol=1e-6)
    camera = Camera.from_dict(meta["camera"])
    pylons = pylons_of_track(load_track(FIXTURES / meta["race"] / "gates.yaml"))
    rows = truth[truth["visible"] > 0.9]
    if rows.empty:
        return
    pose = poses.set_index("frame").loc[rows["frame"]]
    mid = pylons.base_ned[rows["pylon"]] - np.c_[np.zeros((len(rows), 2)), pylons.height[rows["pylon"]] / 2]
    for point, p, q, (_, row) in zip(
        mid,
        pose[["x_E", "y_E", "z_E"]].to_numpy(),
        pose[["e0", "e1", "e2", "e3"]].to_numpy(),
        rows.iterrows(),
        strict=True,
    ):
        pix, ok = camera.project(point[None], p, q)
        assert ok[0]
        assert row.x0 <= pix[0, 0] <= row.x1 and row.y0 <= pix[0, 1] <= row.y1, (name, row.frame, row.pylon)
