"""Decode a cockpit video with PyAV: frames, their PTS and their telemetry-clock time.

Time of a frame comes from the container's presentation timestamp (PTS), never
from a frame counter: ``t_telemetry = t_pts - video_offset`` (docs/architecture.md).
Packets or frames that fail to decode are skipped and counted, so one damaged
stretch of a long video costs only its own frames.

Frames are handed out as their YUV 4:2:0 planes (what H.264 stores): the detector
works on half-resolution colour, which the chroma planes already are, so no
full-resolution colour conversion is ever made.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import av
import numpy as np


class VideoError(Exception):
    """The file cannot be read as a video; the message names the file and the reason."""


@dataclass
class DecodeStats:
    """What decoding saw: frames delivered, frames/packets that failed, and why."""

    frames_decoded: int = 0
    frames_failed: int = 0
    frames_expected: int = 0  # frame count the container announces (0 if unknown)
    errors: list[str] = field(default_factory=list)  # first few error messages, for the report

    def fail(self, message: str, count: int = 1) -> None:
        self.frames_failed += count
        if len(self.errors) < 10:
            self.errors.append(message)


@dataclass(frozen=True)
class VideoInfo:
    path: str
    width: int
    height: int
    fps: float  # nominal frame rate [1/s]
    frames: int  # frame count the container announces (0 if unknown)
    duration: float  # [s], 0 if unknown


@dataclass(frozen=True)
class Frame:
    """One decoded frame: Y (h, w), U and V (h/2, w/2) planes, uint8."""

    index: int  # frame number from the PTS (pts_time * fps), not a decode counter
    pts_time: float  # [s] on the video clock
    time: float  # [s] on the telemetry clock
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    full_range: bool  # True for JPEG/full-range YUV, False for the usual limited (16-235) range


def _open(path: str | Path):
    path = Path(path)
    if not path.is_file():
        raise VideoError(f"{path}: no such file")
    try:
        container = av.open(str(path), mode="r")
    except (av.error.FFmpegError, OSError, ValueError) as exc:  # not a container, truncated moov, ...
        raise VideoError(f"{path}: {_why_unreadable(path)} ({exc.__class__.__name__})") from None
    if not container.streams.video:
        container.close()
        raise VideoError(f"{path}: the file has no video stream")
    return container, container.streams.video[0]


def _why_unreadable(path: Path) -> str:
    """A human reason for a file FFmpeg cannot open: an MP4 cut before its index, or not a video."""
    try:
        with open(path, "rb") as f:
            head = f.read(64)
            f.seek(0, 2)
            size = f.tell()
    except OSError as exc:
        return f"cannot read ({exc.strerror})"
    if size == 0:
        return "empty file, not a video"
    if head[4:8] == b"ftyp":
        return "truncated MP4: the file ends before its index (moov box), e.g. a recording cut before it was closed"
    return "not a video file FFmpeg can read"


def probe(path: str | Path) -> VideoInfo:
    """Size, frame rate and length of a video without decoding it."""
    container, stream = _open(path)
    try:
        return _info(path, stream)
    finally:
        container.close()


def _info(path, stream) -> VideoInfo:
    rate = stream.average_rate or stream.guessed_rate or stream.base_rate
    fps = float(rate) if rate else 0.0
    duration = float(stream.duration * stream.time_base) if stream.duration and stream.time_base else 0.0
    ctx = stream.codec_context
    return VideoInfo(str(path), int(ctx.width), int(ctx.height), fps, int(stream.frames or 0), duration)


def _planes(frame: av.VideoFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Y, U, V planes of a 4:2:0 frame (any other pixel format is converted once by swscale)."""
    name = frame.format.name
    full = name == "yuvj420p"
    if name not in ("yuv420p", "yuvj420p"):
        frame = frame.reformat(format="yuv420p")
    y, u, v = (_plane(p) for p in frame.planes[:3])  # any size: chroma is ceil(h/2) x ceil(w/2), rows padded
    return y, u, v, full


def _plane(plane) -> np.ndarray:
    """One plane as a (height, width) uint8 view, without the row padding (line_size >= width)."""
    a = np.frombuffer(plane, dtype=np.uint8).reshape(plane.height, plane.line_size)
    return a[:, : plane.width]


def iter_frames(
    path: str | Path, video_offset: float = 0.0, stats: DecodeStats | None = None, threads: bool = True
) -> Iterator[Frame]:
    """Yield every decodable frame of the first video stream in presentation order.

    ``stats`` (if given) is updated as frames come: decoded and failed counts. A packet
    that does not decode is skipped (its frame counts as failed); a frame without a PTS
    is skipped too, since its time would be invented.
    """
    stats = stats if stats is not None else DecodeStats()
    container, stream = _open(path)
    info = _info(path, stream)
    if threads:
        stream.thread_type = "AUTO"  # frame + slice threads over the available cores
    time_base = float(stream.time_base)
    start = stream.start_time or 0
    fps = info.fps
    stats.frames_expected = info.frames
    try:
        for packet in _packets(container, stream, stats):
            try:
                frames = packet.decode()
            except av.error.FFmpegError as exc:
                stats.fail(f"packet at pts {packet.pts}: {exc}")
                continue
            for frame in frames:
                pts = frame.pts if frame.pts is not None else frame.best_effort_timestamp
                if pts is None or frame.is_corrupt:
                    stats.fail(f"frame without PTS or corrupt (after {stats.frames_decoded} frames)")
                    continue
                pts_time = (pts - start) * time_base
                y, u, v, full = _planes(frame)
                stats.frames_decoded += 1
                index = int(round(pts_time * fps)) if fps > 0 else stats.frames_decoded - 1
                yield Frame(index, pts_time, pts_time - video_offset, y, u, v, full)
    finally:
        container.close()


def _packets(container, stream, stats: DecodeStats):
    """Demux packets; a read error mid-file (truncated data) ends the stream, counted once."""
    demux = container.demux(stream)
    while True:
        try:
            packet = next(demux)
        except StopIteration:
            return
        except av.error.FFmpegError as exc:
            stats.fail(f"demux stopped: {exc}")
            return
        yield packet  # the final empty packet flushes the decoder


_END = object()


def prefetch(frames: Iterator[Frame], depth: int = 4) -> Iterator[Frame]:
    """Decode ahead in a background thread (PyAV releases the GIL while FFmpeg decodes), so that
    decoding overlaps the caller's image processing; exceptions are re-raised in the caller."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def work():
        try:
            for f in frames:
                while not stop.is_set():
                    try:
                        q.put(f, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(_END)
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer
            q.put(exc)

    thread = threading.Thread(target=work, name="racepath-decode", daemon=True)
    thread.start()
    try:
        while True:
            item = q.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        thread.join(timeout=5.0)
