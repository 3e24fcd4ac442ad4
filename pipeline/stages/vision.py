"""The vision stage as the end-to-end job calls it: video -> detections, passages, camera fixes.

A thin adapter over the ``vision`` package (which never imports pipeline): the
Track becomes a ``vision.course.Course``, the telemetry gives the attitude and
position priors, and the result comes back as a :class:`pipeline.runner.VisionOutput`.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import av
import numpy as np

from pipeline.errors import RacepathError
from pipeline.io.camera_file import camera_for_video
from pipeline.stages.progress import Progress, stage
from pipeline.stages.results import Detections, VideoInfo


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


@contextlib.contextmanager
def _frame_progress(video: Path):
    """Progress bar over the decoded frames (wraps vision.stage's frame iterator for the call)."""
    import vision.stage as vstage

    with av.open(str(video)) as container:
        s = container.streams.video[0]
        total = int(s.frames or 0)
        if not total and s.duration and s.average_rate:
            total = int(float(s.duration * s.time_base) * float(s.average_rate))
    original = vstage.iter_frames
    bar = Progress("video", total)

    def counted(*args, **kwargs):
        for frame in original(*args, **kwargs):
            bar.update()
            yield frame

    vstage.iter_frames = counted
    try:
        yield
    finally:
        vstage.iter_frames = original
        bar.close()


# The vision stage takes the AHRS attitude as a prior (pylons near-vertical after removing the roll) and
# GPS north/east as association hints.  Measured on the demo race (seed 1, 2 laps, 640x360) with the
# current vision/: with the attitude 18 of 18 passages, timing within 2 ms of the truth; without it 16 of 18
# (RMS 24 ms, colour order only; the switch stays for such comparisons).
USE_ATTITUDE = True


def run_vision_stage(video: Path, track, tel, video_offset: float, camera_file=None, use_attitude: bool = USE_ATTITUDE):
    """Detections, passages and camera fixes of ``video``, with GPS (and optionally the AHRS attitude) as priors.

    Fixes with a non-finite value are dropped (and counted in ``stats['fixes_dropped']``)."""
    from pipeline.cli.vision import course_of_track, fixes_frame, telemetry_inputs
    from pipeline.stages.job import VisionOutput
    from vision.decode import VideoError
    from vision.stage import run_vision as vision_run

    camera = camera_for_video(video, camera_file)
    attitude, gps = telemetry_inputs(tel)
    if not use_attitude:
        attitude = None
    try:
        with _frame_progress(video):
            res = vision_run(video, course_of_track(track), camera, video_offset, attitude=attitude, gps=gps,
                             keep_detections=True)
    except VideoError as exc:
        raise RacepathError(str(exc)) from None
    for m in res.messages:
        stage(f"vision: {m}")
    frames = np.array(sorted(res.frame_times))
    frame_times = np.array([res.frame_times[k] for k in frames])
    det_frame, mins, sizes, labels, conf = [], [], [], [], []
    index_of = {k: i for i, k in enumerate(frames)}
    for k in frames:
        for d in res.detections.get(k, []):
            x0, y0, x1, y1 = d.blob.box
            det_frame.append(index_of[k])
            mins.append((x0, y0))
            sizes.append((x1 - x0, y1 - y0))
            labels.append(d.blob.colour)
            conf.append(d.confidence)
    detections = Detections(np.asarray(det_frame, int), np.asarray(mins, float).reshape(-1, 2),
                            np.asarray(sizes, float).reshape(-1, 2), tuple(labels), np.asarray(conf, float))
    info = VideoInfo(str(video), video_offset, frame_times + video_offset)
    fixes = fixes_frame(res.fixes)
    finite = np.all(np.isfinite(fixes.select_dtypes("number").to_numpy(float)), axis=1)
    if not finite.all():
        stage(f"vision: {int((~finite).sum())} fix(es) with a non-finite value dropped")
    fixes = fixes[finite].reset_index(drop=True)
    stats = {"frames_decoded": res.stats.frames_decoded, "frames_failed": res.stats.frames_failed,
             "frames_with_pylons": res.frames_with_pylons, "fixes": len(fixes), "candidates": len(res.candidates),
             "fixes_dropped": int((~finite).sum())}
    return VisionOutput(fixes=fixes, video=info, detections=detections, frame_times=frame_times, stats=stats)
