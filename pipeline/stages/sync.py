"""Automatic video <-> telemetry synchronisation (the default of ``racepath run`` without an offset).

The video's roll increments about the optical axis (:mod:`vision.ego_rotation`) against the
gyro's (:mod:`vision.clock_sync`): the offset with its 1-sigma uncertainty, or one clear
error when the video does not overlap the log or cannot be told apart from another stretch
of it.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.errors import RacepathError
from pipeline.io.camera_file import camera_for_video
from pipeline.stages.progress import Progress
from vision.clock_sync import SyncError, SyncResult, synchronise
from vision.decode import VideoError, iter_frames, prefetch, probe
from vision.ego_rotation import roll_increments


def synchronise_video(video: str | Path, tel, camera_file=None) -> SyncResult:
    """The offset of ``video`` against the telemetry ``tel`` (t_telemetry = t_pts - offset)."""
    video = Path(video)
    camera = camera_for_video(video, camera_file)
    if len(tel.imu) < 2:
        raise RacepathError("automatic video sync needs the gyro (imu p q r) in the telemetry")
    try:
        info = probe(video)
        camera = camera if camera.size == (info.width, info.height) else camera.resized((info.width, info.height))
        with Progress("sync", info.frames or int(info.duration * info.fps)) as bar:
            inc = roll_increments(prefetch(iter_frames(video)), (camera.K[0, 2], camera.K[1, 2]),
                                  progress=bar.update)
    except VideoError as exc:
        raise RacepathError(str(exc)) from None
    # a rolling-shutter image is exposed readout_time after its first row: its mean time is half of it later
    half = 0.5 * camera.readout_time
    try:
        return synchronise(inc.t0 + half, inc.t1 + half, inc.dtheta, inc.ok, tel.imu.time, tel.imu.values[:, 3:6],
                           camera.rotation[:, 2])
    except SyncError as exc:
        raise RacepathError(f"{video}: cannot synchronise with the telemetry: {exc}") from None
