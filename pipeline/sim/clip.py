"""Cockpit video of a simulated race: race folder -> clip.mp4 + clip.json + clip_truth.csv + clip_poses.csv.

Time (docs/architecture.md): frame k has PTS k / fps (the first at 0) and telemetry time
``t = k / fps - video_offset``.  A clip starting at telemetry time ``start`` therefore has
``video_offset = -start``; a whole race filmed by a camera whose clock runs ``X`` s ahead
of the logger has ``video_offset = X`` and starts at ``-X`` (the first frames, before the
logger's first sample, are flown straight on from the first truth sample).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import RacepathError
from pipeline.io.atomic import atomic_path, write_table
from pipeline.io.sidecar import write_sidecar
from pipeline.io.track import Track, load_track
from pipeline.sim.cockpit.pose import MAX_EXTRAPOLATION, interpolate_poses, quat_multiply, vibration
from pipeline.sim.cockpit.renderer import TRUTH_COLUMNS, Renderer
from pipeline.sim.cockpit.scene import Environment, Pylons
from pipeline.sim.cockpit.video import H264Writer
from vision.camera import Camera

TRUTH_FILE = "truth_highrate.parquet"
POSE_COLUMNS = ("time", "e0", "e1", "e2", "e3", "x_E", "y_E", "z_E")
CLIP_TRUTH_COLUMNS = ("frame", "pts", "time", *TRUTH_COLUMNS)


@dataclass
class ClipResult:
    video: Path
    sidecar: Path
    truth: Path
    poses: Path
    frames: int
    seconds: float  # wall time of rendering and encoding
    video_offset: float

    @property
    def fps_rendered(self) -> float:
        return self.frames / max(self.seconds, 1e-9)


def pylons_of_track(track: Track) -> Pylons:
    """The renderer's light description of every pylon of a track (k = 2 per gate, in track order)."""
    base, height, colour, gate_id, index = [], [], [], [], []
    for gid in track.order:
        gate = track.gate(gid)
        for i, pylon in enumerate(gate.pylons):
            base.append(pylon)
            height.append(gate.height)
            colour.append(gate.colour)
            gate_id.append(gid)
            index.append(i)
    try:
        return Pylons(np.array(base), np.array(height), tuple(colour), tuple(gate_id), np.array(index))
    except ValueError as exc:
        raise RacepathError(f"{track.source}: {exc}") from None


def load_truth_poses(race_dir: Path) -> pd.DataFrame:
    """The high-rate truth poses of a race folder (columns POSE_COLUMNS), validated."""
    path = race_dir / TRUTH_FILE
    if not path.is_file():
        raise RacepathError(f"{race_dir}: not a race folder: missing {TRUTH_FILE}")
    try:
        truth = pd.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise RacepathError(f"{path}: cannot read: {exc}") from None
    missing = [c for c in POSE_COLUMNS if c not in truth.columns]
    if missing:
        raise RacepathError(f"{path}: missing column(s) {', '.join(missing)}")
    truth = truth[list(POSE_COLUMNS)]
    values = truth.to_numpy(dtype=float)
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        raise RacepathError(f"{path}: row {int(np.argmax(bad))}: non-finite pose value")
    if len(truth) < 2 or np.any(np.diff(values[:, 0]) <= 0):
        raise RacepathError(f"{path}: 'time' must increase strictly over at least 2 rows")
    return truth


MAX_CRF = 51  # x264's constant-rate-factor scale for 8-bit video: 0 (lossless) to 51; beyond, the encoder fails


def frame_schedule(t_first: float, t_last: float, fps: float, start, end, video_offset):
    """(telemetry times of the frames, video_offset) for the requested clip window."""
    if fps <= 0 or not math.isfinite(fps):
        raise RacepathError(f"--fps must be positive, got {fps}")
    if start is not None and video_offset is not None:
        raise RacepathError("give --start or --video-offset, not both (the first frame has PTS 0: offset = -start)")
    if start is None:
        start = -video_offset if video_offset is not None else t_first
    end = t_last if end is None else end
    lo, hi = t_first - MAX_EXTRAPOLATION, t_last + MAX_EXTRAPOLATION
    if not (lo <= start <= hi and lo <= end <= hi):
        raise RacepathError(f"clip [{start:.3f}, {end:.3f}] s lies outside the truth [{t_first:.3f}, {t_last:.3f}] s")
    if end <= start:
        raise RacepathError(f"--end {end} must be after --start {start}")
    n = int(math.floor((end - start) * fps + 1e-9)) + 1
    return start + np.arange(n) / fps, -float(start)


def render_race_clip(
    race_dir,
    out,
    size=(1280, 720),
    fps: float = 30.0,
    start: float | None = None,
    end: float | None = None,
    video_offset: float | None = None,
    camera: Camera | None = None,
    env: Environment | None = None,
    crf: int = 23,
    progress=None,
    bitrate: int | None = None,
) -> Path:
    """Render ``race_dir``'s cockpit video to ``out`` (.mp4) with its sidecar and truth; returns ``out``.

    ``camera`` defaults to ``Camera.default(size)``; ``env`` to the demo's venue.  ``bitrate`` [bit/s]
    encodes at that average rate instead of the constant quality ``crf``.
    ``progress(done, total, seconds)`` is called every second or so."""
    return render_clip(race_dir, out, size, fps, start, end, video_offset, camera, env, crf, progress, bitrate).video


def render_clip(
    race_dir,
    out,
    size=(1280, 720),
    fps=30.0,
    start=None,
    end=None,
    video_offset=None,
    camera=None,
    env=None,
    crf=23,
    progress=None,
    bitrate=None,
) -> ClipResult:
    """:func:`render_race_clip` returning the :class:`ClipResult` (paths, frame count, timing)."""
    race_dir, out = Path(race_dir), Path(out)
    if out.suffix.lower() != ".mp4":
        raise RacepathError(f"{out}: the clip must be an .mp4 file")
    track = load_track(race_dir / "gates.yaml") if (race_dir / "gates.yaml").is_file() else None
    if track is None:
        raise RacepathError(f"{race_dir}: not a race folder: missing gates.yaml")
    truth = load_truth_poses(race_dir)
    t = truth["time"].to_numpy()
    if isinstance(crf, bool) or not isinstance(crf, int) or not 0 <= crf <= MAX_CRF:
        raise RacepathError(f"--crf must be a whole number from 0 to {MAX_CRF} (x264's quality scale), got {crf!r}")
    times, offset = frame_schedule(float(t[0]), float(t[-1]), fps, start, end, video_offset)
    camera = camera or Camera.default(tuple(size))
    if camera.size != tuple(size):
        camera = camera.resized(tuple(size))
    env = env or Environment()
    truth_pos, truth_quat = truth[["x_E", "y_E", "z_E"]].to_numpy(), truth[["e0", "e1", "e2", "e3"]].to_numpy()
    pos, quat, rates = interpolate_poses(t, truth_pos, truth_quat, times)
    renderer = Renderer(camera, pylons_of_track(track), env)
    offsets = renderer.band_offsets()
    band_pos = band_quat = None
    if offsets.size:  # rolling shutter: the pose of every row band of every frame
        band_pos, band_quat, _ = interpolate_poses(t, truth_pos, truth_quat, (times[:, None] + offsets).ravel())
        band_pos = band_pos.reshape(len(times), offsets.size, 3)
        band_quat = band_quat.reshape(len(times), offsets.size, 4)
    jitter = vibration(times, env)
    rows = []
    began = last = time.perf_counter()
    truth_path = out.with_name(out.stem + "_truth.csv")
    poses_path = out.with_name(out.stem + "_poses.csv")
    with atomic_path(out) as tmp:
        with H264Writer(tmp, fps, camera.size, crf=crf, bitrate=bitrate) as writer:
            for k in range(len(times)):
                bands = None
                if band_pos is not None:
                    bands = (band_pos[k], [quat_multiply(q, jitter[k]) for q in band_quat[k]])
                frame = renderer.render(pos[k], quat_multiply(quat[k], jitter[k]), rates[k], bands)
                writer.write(frame.image)
                pts = k / fps
                rows.extend((k, pts, times[k], *row) for row in frame.truth)
                now = time.perf_counter()
                if progress and (now - last > 1.0 or k == len(times) - 1):
                    progress(k + 1, len(times), now - began)
                    last = now
    seconds = time.perf_counter() - began
    table = pd.DataFrame(rows, columns=list(CLIP_TRUTH_COLUMNS))
    write_table(truth_path, table)
    poses = pd.DataFrame({"frame": np.arange(len(times)), "pts": np.arange(len(times)) / fps, "time": times})
    for name, column in zip(
        ("x_E", "y_E", "z_E", "e0", "e1", "e2", "e3", "p", "q", "r"), np.hstack([pos, quat, rates]).T, strict=True
    ):
        poses[name] = column
    write_table(poses_path, poses)
    meta = {
        "video": out.name,
        "video_offset": offset,
        "time_mapping": "t_telemetry = t_pts - video_offset",
        "fps": float(fps),
        "width": camera.width,
        "height": camera.height,
        "frames": len(times),
        "start": float(times[0]),
        "end": float(times[-1]),
        "race": str(race_dir.resolve()),
        "truth": truth_path.name,
        "poses": poses_path.name,
        "camera": camera.to_dict(),
        "pylon": env.pylon_style.to_dict(),
        "environment": {k: v for k, v in dataclasses.asdict(env).items() if k != "pylon_style"},
        "bitrate": bitrate,
    }
    sidecar = write_sidecar(out, meta)
    return ClipResult(out, sidecar, truth_path, poses_path, len(times), seconds, offset)


def print_progress(done, total, seconds):
    print(
        f"\rrender  {done}/{total} frames  {done / max(seconds, 1e-9):.1f} frames/s",
        end="",
        file=sys.stderr,
        flush=True,
    )
    if done == total:
        print(file=sys.stderr)
