"""The vision stage as the end-to-end job calls it: video -> detections, passages, camera fixes.

A thin adapter over the ``vision`` package (which never imports pipeline): the
Track becomes a ``vision.course.Course``, the telemetry gives the attitude and
position priors, and the result comes back as a :class:`pipeline.runner.VisionOutput`.
"""

from __future__ import annotations

from pathlib import Path

import av

from pipeline.errors import RacepathError


def check_video(path: Path) -> None:
    """Fail early, with one line, on a missing file or a file that is not a video."""
    path = Path(path)
    if not path.is_file():
        raise RacepathError(f"{path}: no such video file")
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise RacepathError(f"{path}: the file has no video stream")
            stream = container.streams.video[0]
            for _ in container.decode(stream):
                return
    except av.error.FFmpegError as exc:
        raise RacepathError(f"{path}: not a readable video ({type(exc).__name__}: {exc})") from None
    raise RacepathError(f"{path}: the video has no decodable frame")
