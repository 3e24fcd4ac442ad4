"""The camera calibration a user supplies (`--camera`), or the one a clip carries.

One reader for every command: a YAML or JSON file (YAML parses JSON too) holding the
calibration of docs/architecture.md ("Camera"), or a clip sidecar whose ``camera`` key
holds it.  Without a file, the clip's sidecar (:mod:`pipeline.io.sidecar`) gives it, else the
renderer's default camera at the video's size.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.errors import RacepathError
from pipeline.io.sidecar import read_sidecar
from pipeline.io.strict_yaml import read_yaml
from vision.camera import Camera
from vision.decode import VideoError, probe


def _camera_from(data, src: str) -> Camera:
    if isinstance(data, dict) and "camera" in data and "K" not in data:
        data = data["camera"]  # a clip sidecar
    try:
        return Camera.from_dict(data)
    except (ValueError, TypeError, KeyError) as exc:
        raise RacepathError(f"{src}: not a camera calibration: {exc}") from None


def read_camera_file(path: str | Path) -> Camera:
    """A calibration file (YAML/JSON, or a clip sidecar); bad files raise RacepathError naming them."""
    return _camera_from(read_yaml(path), str(path))


def camera_for_video(video: str | Path, camera_file: str | Path | None = None) -> Camera:
    """``camera_file`` if given, else the clip's sidecar ``.json``, else the default at the video's size."""
    if camera_file is not None:
        return read_camera_file(camera_file)
    side = read_sidecar(video)
    if side is not None and side.camera is not None:
        return _camera_from(side.camera, str(side.path))
    try:
        info = probe(video)
    except VideoError:
        return Camera.default()
    return Camera.default((info.width, info.height))
