"""Footage without telemetry (issue 12): the generic pylon detector (no paint model) and the level frame
from the horizon.

Synthetic frames: pale sky over dark water (horizon at row 100 of 240), sensor noise 2 DN, pylons 160 px
tall standing on the water. The colour windows of vision.params know two paints (the renderer's red and
blue); a green-banded white pylon is a paint they do not know.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vision.camera import Camera, mount_rotation
from vision.generic import generic_blobs
from vision.horizon import horizon_attitude
from vision.params import DetectorParams
from vision.planes import planes_from_yuv

H, W = 240, 320
TOP, BASE = 40, 200  # [px] rows of a pylon's top and base
SKY, WATER = (230, 205, 180), (80, 55, 25)  # BGR
WHITE, GREEN, RED = (235, 235, 235), (40, 150, 30), (30, 30, 200)
NINTH = 1.0 / 9.0
LEVEL = np.array([1.0, 0.0])  # the image of the world horizontal: a level camera


def _pylon(img, centre: float, fabric, bands):
    rows = np.arange(TOP, BASE + 1)
    f = (BASE - rows) / (BASE - TOP)  # height fraction from the base
    width = 24.0 + (6.0 - 24.0) * f  # a cone 5:1 (base : top)
    inside = np.abs(np.arange(W)[None, :] - centre) <= 0.5 * width[:, None]
    paint = np.tile(np.array(fabric, float), (len(rows), 1))
    for lo, hi, colour in bands:
        paint[(f >= lo) & (f < hi)] = colour
    block = img[TOP : BASE + 1]
    block[inside] = np.broadcast_to(paint[:, None, :], block.shape)[inside]


def _planes(img):
    img = np.clip(img + np.random.default_rng(3).normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    half = (img.shape[1] // 2, img.shape[0] // 2)
    cr = cv2.resize(ycc[..., 1], half, interpolation=cv2.INTER_AREA)
    cb = cv2.resize(ycc[..., 2], half, interpolation=cv2.INTER_AREA)
    return planes_from_yuv(ycc[..., 0].copy(), cb, cr, full_range=True)


def _scene(**objects):
    img = np.empty((H, W, 3), float)
    img[:100], img[100:] = SKY, WATER
    if objects.get("green_banded"):  # white fabric, green bands: the banded design in a paint nobody measured
        _pylon(img, 150.0, WHITE, [(NINTH, 2 * NINTH, GREEN), (4 * NINTH, 5 * NINTH, GREEN), (6 * NINTH, 1.0, GREEN)])
    if objects.get("red_pylon"):
        _pylon(img, 60.0, RED, [(0.30, 0.36, WHITE), (0.60, 0.66, WHITE), (0.92, 1.0, WHITE)])
    if objects.get("scenery"):
        img[88:104, 200:300] = (40, 50, 190)  # a row of red roofs on the far shore: wide, short
        img[92:98, 170:190] = (40, 50, 190)  # a single roof
        img[150:160, 220:280] = (30, 30, 200)  # a red boat's hull ...
        img[160:163, 180:300] = WHITE  # ... and its wake
        img[130:150, 250:254] = WHITE  # its white mast: thin, vertical, but no colour
    return _planes(img)


@pytest.mark.parametrize("horizontal", [LEVEL, None], ids=["roll known", "roll unknown"])
def test_a_banded_pylon_of_a_paint_the_colour_windows_do_not_know_is_found_whole(horizontal):
    assert "green" not in DetectorParams().colours  # the colour detector could not look for it
    blobs = generic_blobs(_scene(green_banded=True), ["green", "red"], DetectorParams(), horizontal)
    assert [b.colour for b in blobs] == ["green"]
    x0, y0, x1, y1 = blobs[0].box
    true_height = BASE - TOP + 1
    assert y0 <= TOP + 0.04 * true_height and y1 >= BASE - 0.04 * true_height  # base to top, not one band
    assert y1 - y0 <= 1.05 * true_height and 135 <= 0.5 * (x0 + x1) <= 165
    assert blobs[0].wide_end[1] > 0.9  # the base (the wider end) is down


def test_red_roofs_a_red_boat_and_a_white_mast_are_not_pylons_and_the_red_pylon_beside_them_is():
    blobs = generic_blobs(_scene(red_pylon=True, scenery=True), ["red", "blue"], DetectorParams(), LEVEL)
    assert len(blobs) == 1 and blobs[0].colour == "red"
    x0, y0, x1, y1 = blobs[0].box
    assert abs(0.5 * (x0 + x1) - 60.0) < 5.0 and y1 - y0 >= 0.9 * (BASE - TOP + 1)
    assert generic_blobs(_scene(scenery=True), ["red", "blue"], DetectorParams(), LEVEL) == []


def _horizon_frame(camera: Camera, roll: float, pitch: float):
    """Sky above the level plane, water below, through the camera model (the fisheye's horizon is curved)."""
    v, u = np.mgrid[0:camera.height, 0:camera.width]
    rays, ok = camera.bearings(np.stack([u.ravel(), v.ravel()], axis=1).astype(float))
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    up = -np.array([-sp, sr * cp, cr * cp]) @ camera.rotation  # world up in camera axes
    sky = (np.where(ok[:, None], rays, 0.0) @ up > 0).reshape(camera.height, camera.width)
    img = np.where(sky[..., None], np.array(SKY, float), np.array(WATER, float))
    return _planes(img)


@pytest.mark.parametrize("model", ["pinhole", "fisheye"])
@pytest.mark.parametrize("roll_deg,pitch_deg", [(0.0, 0.0), (35.0, 4.0), (-70.0, -8.0), (120.0, 10.0)])
def test_the_horizon_gives_the_cameras_roll_and_pitch(model, roll_deg, pitch_deg):
    camera = Camera.from_fov((320, 180), 100.0, model=model, rotation=mount_rotation(pitch_deg=-5.0))
    planes = _horizon_frame(camera, np.radians(roll_deg), np.radians(pitch_deg))
    roll, pitch = horizon_attitude(planes, camera)
    assert abs(np.degrees(np.angle(np.exp(1j * (roll - np.radians(roll_deg)))))) <= 2.0
    assert abs(np.degrees(pitch) - pitch_deg) <= 3.0
    # searched about a prior roll within the window: the same answer
    again = horizon_attitude(planes, camera, np.radians(roll_deg + 15.0))
    assert again is not None and abs(np.degrees(again[0] - roll)) <= 1.0


def test_no_horizon_in_a_uniform_haze():
    camera = Camera.from_fov((320, 180), 100.0, model="pinhole")
    haze = np.full((180, 320, 3), 200.0)
    assert horizon_attitude(_planes(haze), camera) is None


def test_the_stage_without_telemetry_with_the_generic_detector_finds_the_first_gate_of_a_fixture_clip():
    """The renderer's g1_g2 fixture (640x360), its first 40 frames (3.0-4.3 s; G1 at 4.0 s): no attitude, no GPS, the
    generic detector and the horizon's level frame: one passage, gate G1, within 10 ms of the CG crossing."""
    import json

    import pandas as pd

    from pipeline.io.track import load_track
    from pipeline.stages.vision import course_of_track
    from tests.support.vision_race import FIXTURES
    from vision.stage import VisionParams, run_vision

    meta = json.loads((FIXTURES / "g1_g2.json").read_text())
    res = run_vision(FIXTURES / "g1_g2.mp4", course_of_track(load_track(FIXTURES / "race" / "gates.yaml")),
                     Camera.from_dict(meta["camera"]), meta["video_offset"], params=VisionParams(generic=True),
                     max_frames=40)
    truth = pd.read_csv(FIXTURES / "race" / "passages.csv").set_index(["gate_id", "lap"])
    assert [(f.gate_id, f.lap) for f in res.fixes] == [("G1", 1)]
    assert abs(res.fixes[0].time - truth.loc[("G1", 1), "time"]) < 0.010
