"""The camera calibration a user supplies (`--camera`), or the one a clip carries.

One reader for every command: a YAML or JSON file (YAML parses JSON too) holding the
calibration of docs/architecture.md ("Camera"), or a clip sidecar whose ``camera`` key
holds it.  Without a file, the clip's sidecar (:mod:`pipeline.io.sidecar`) gives it, else the
renderer's default camera at the video's size.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import RacepathError
from pipeline.io.sidecar import read_sidecar
from pipeline.io.strict_yaml import read_yaml
from vision.camera import Camera
from vision.decode import VideoError, probe

# Farthest a cockpit or wing camera sits from the airplane's reference point [m]: half the span of the
# largest race airplane (Edge 540 / MXS-R: 7.4 m span, 6.3 m long) is 3.7 m; 10 m is beyond any airframe.
# A lever arm past it is a unit mistake (millimetres: [-400, 0, -500]).
MAX_LEVER_ARM = 10.0


def _camera_from(data, src: str) -> Camera:
    if isinstance(data, dict) and "camera" in data and "K" not in data:
        data = data["camera"]  # a clip sidecar
    try:
        camera = Camera.from_dict(data)
    except (ValueError, TypeError, KeyError) as exc:
        raise RacepathError(f"{src}: not a camera calibration: {exc}") from None
    fx, fy, cx, cy = camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2]
    if not (0.0 <= cx <= camera.width and 0.0 <= cy <= camera.height):
        raise RacepathError(
            f"{src}: the principal point ({cx:g}, {cy:g}) lies outside the {camera.width}x{camera.height} image: "
            "a lens's optical axis crosses its image "
            "(K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels of this size)")
    if not 0.5 <= fx / fy <= 2.0:
        raise RacepathError(
            f"{src}: fx = {fx:g} and fy = {fy:g} px: pixels {fx / fy:.2f} times as wide as high; a video's pixels "
            "are square or nearly (non-square DV pixels 0.9-1.2, anamorphic lenses up to 2): "
            "fx and fy of one calibration?")
    arm = float(np.linalg.norm(camera.lever_arm))
    if arm > MAX_LEVER_ARM:
        raise RacepathError(
            f"{src}: mount.lever_arm {camera.lever_arm.tolist()} is {arm:g} m from the reference point, farther than "
            f"{MAX_LEVER_ARM:g} m (beyond any race airframe): metres expected (millimetres?)")
    return camera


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
        if info.fps > 0 and camera.readout_time > 1.0 / info.fps:
            raise RacepathError(
                f"{src}: readout_time {camera.readout_time:g} s is longer than a frame of {video} "
                f"({1.0 / info.fps:.4f} s at {info.fps:g} fps): a rolling shutter reads every row within one "
                "frame period (seconds expected: milliseconds?)")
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
