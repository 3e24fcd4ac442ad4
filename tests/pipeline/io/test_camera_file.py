"""One reader for camera calibrations: YAML and JSON files, clip sidecars, clear errors."""

import json

import numpy as np
import pytest
import yaml

from pipeline.errors import RacepathError
from pipeline.io.camera_file import camera_for_video, read_camera_file
from vision.camera import Camera

FIXTURE = "tests/fixtures/g1_g2.mp4"


def _same(a: Camera, b: Camera):
    pts = np.array([[50.0, 3.0, -10.0], [120.0, -8.0, -20.0]])
    q = np.array([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(a.project(pts, np.zeros(3), q)[0], b.project(pts, np.zeros(3), q)[0])


def test_calibration_round_trips_through_yaml_json_and_a_sidecar(tmp_path):
    cam = Camera.default((320, 180))
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cam.to_dict()))
    (tmp_path / "c.json").write_text(json.dumps(cam.to_dict()))
    (tmp_path / "clip.json").write_text(json.dumps({"video_offset": 0.1, "camera": cam.to_dict()}))
    for name in ("c.yaml", "c.json", "clip.json"):
        _same(read_camera_file(tmp_path / name), cam)


def test_video_without_file_uses_its_sidecar():
    sidecar = json.loads(open(FIXTURE.replace(".mp4", ".json")).read())
    _same(camera_for_video(FIXTURE), Camera.from_dict(sidecar["camera"]))


def test_bad_calibration_file_names_the_file(tmp_path):
    bad = tmp_path / "cam.yaml"
    bad.write_text("K: not a matrix\n")
    with pytest.raises(RacepathError, match="cam.yaml"):
        read_camera_file(bad)
    with pytest.raises(RacepathError, match="missing.yaml"):
        read_camera_file(tmp_path / "missing.yaml")


@pytest.mark.parametrize("size,fits", [((1920, 1080), True), ((320, 180), True), ((640, 480), False),
                                       ((640, 362), False)])
def test_calibration_of_another_aspect_ratio_is_refused_not_stretched(tmp_path, size, fits):
    """Before: a 4:3 calibration on the 16:9 clip (640x360) was stretched silently."""
    path = tmp_path / "cam.yaml"
    path.write_text(yaml.safe_dump(Camera.default(size).to_dict()))
    if fits:
        assert camera_for_video(FIXTURE, path).width == size[0]
    else:
        with pytest.raises(RacepathError, match=rf"cam\.yaml: calibration of a {size[0]}x{size[1]} image .* 640x360"):
            camera_for_video(FIXTURE, path)
