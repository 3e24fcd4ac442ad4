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
    """``camera_file`` if given, else the clip's sidecar ``.json``, else the default at the video's size.

    A calibration is scaled to the video's size by the vision stage; one of another aspect ratio
    (another sensor mode or crop) would be stretched, so it raises RacepathError naming both."""
    try:
        info = probe(video)
    except VideoError:
        info = None  # the vision stage reports the unreadable video
    camera, src = None, None
    if camera_file is not None:
        camera, src = read_camera_file(camera_file), str(camera_file)
    else:
        side = read_sidecar(video)
        if side is not None and side.camera is not None:
            camera, src = _camera_from(side.camera, str(side.path)), str(side.path)
    if camera is None:
        return Camera.default((info.width, info.height)) if info is not None else Camera.default()
    if info is not None:
        check_aspect(camera, (info.width, info.height), src, video)
    return camera


def check_aspect(camera: Camera, size: tuple[int, int], src: str, video) -> None:
    """The calibration scaled to the video's width must give its height within one pixel (rounding of a resize)."""
    w, h = size
    if abs(camera.height * w / camera.width - h) > 1.0:
        raise RacepathError(
            f"{src}: calibration of a {camera.width}x{camera.height} image (aspect {camera.width / camera.height:.3f}) "
            f"does not fit the video {video} of {w}x{h} ({w / h:.3f}): a calibration of another camera mode or "
            f"crop would be stretched; calibrate this mode"
        )
