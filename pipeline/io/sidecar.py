"""The clip sidecar ``<video>.json``: one writer (the clip maker) and one reader (every command).

A sidecar holds what the video file cannot: ``video_offset`` [s] (t_telemetry = t_pts -
video_offset), the ``camera`` calibration, and for rendered clips the names of their truth
files.  It is found beside the video path as given and, for a symlink, beside the file the
link points to (the real file's sidecar wins when both exist).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.errors import RacepathError
from pipeline.io.atomic import write_text
from pipeline.io.strict_yaml import brief, finite_number, read_yaml


@dataclass(frozen=True)
class Sidecar:
    path: Path
    video_offset: float | None  # None: the sidecar does not say
    camera: dict | None  # the calibration mapping (vision.camera.Camera.from_dict), None if absent
    data: dict = field(default_factory=dict)  # every key as written


def sidecar_path(video: str | Path) -> Path | None:
    """The sidecar of ``video``: beside the real file (symlinks resolved), else beside the path given."""
    video = Path(video)
    for candidate in (video.resolve().with_suffix(".json"), video.with_suffix(".json")):
        if candidate.is_file():
            return candidate
    return None


def read_sidecar(video: str | Path) -> Sidecar | None:
    """The video's sidecar, or None without one; a malformed sidecar raises RacepathError naming it."""
    path = sidecar_path(video)
    if path is None:
        return None
    data = read_yaml(path)  # YAML parses JSON; errors name the file and line
    if not isinstance(data, dict):
        raise RacepathError(f"{path}: a clip sidecar must be a JSON object")
    offset = data.get("video_offset")
    if offset is not None:
        number = finite_number(offset)
        if number is None:
            raise RacepathError(f"{path}: video_offset must be a finite number of seconds, got {brief(offset)}")
        offset = number
    camera = data.get("camera")
    if camera is not None and not isinstance(camera, dict):
        raise RacepathError(f"{path}: camera must be a mapping (a calibration)")
    return Sidecar(path, offset, camera, data)


def write_sidecar(video: str | Path, data: dict) -> Path:
    """Write ``<video>.json`` atomically; returns its path."""
    path = Path(video).with_suffix(".json")
    write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")  # strict JSON: never a bare NaN
    return path


def offset_source(video: str | Path, given: float | None) -> str:
    """Where :func:`video_offset_for` takes the offset from, for the user to see (never a silent 0 s)."""
    if given is not None:
        return "--video-offset"
    side = read_sidecar(video)
    if side is not None and side.video_offset is not None:
        return f"sidecar {side.path}"
    return f"no --video-offset and no sidecar {Path(video).with_suffix('.json').name} with one: 0 s assumed"


def video_offset_for(video: str | Path, given: float | None) -> float:
    """The offset given on the command line, else the sidecar's, else 0 s (the two clocks agree)."""
    if given is not None:
        return float(given)
    side = read_sidecar(video)
    return side.video_offset if side is not None and side.video_offset is not None else 0.0
