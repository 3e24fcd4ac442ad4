"""H.264 video in and out with PyAV: the container's PTS define the frame times.

Written clips are H.264 (libx264), yuv420p, without B-frames (Rerun's viewer can skip
frames with them; docs RERUN.md), the first frame at PTS 0 (OpenCV reports times from
the stream start, PyAV the raw PTS: they agree only when the stream starts at 0).
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import numpy as np


class H264Writer:
    """Encode BGR uint8 frames at a constant rate; frame k gets PTS k / fps.

    ``crf`` is x264's constant rate factor (lower = better, 23 = its default), ``bitrate``
    [bit/s] an average bit rate instead of it (1 Mbit/s: a heavily compressed live feed),
    ``preset`` its speed/size trade-off.  Use as a context manager."""

    def __init__(
        self, path, fps: float, size: tuple[int, int], crf: int = 23, preset: str = "veryfast",
        bitrate: int | None = None,
    ):
        width, height = size
        if width % 2 or height % 2:
            raise ValueError(f"video: yuv420p needs an even frame size, got {width}x{height}")
        self.rate = Fraction(fps).limit_denominator(1001)
        self.container = av.open(str(path), "w", format="mp4")
        self.stream = self.container.add_stream("libx264", rate=self.rate)
        self.stream.width, self.stream.height = width, height
        self.stream.pix_fmt = "yuv420p"
        self.stream.options = {"bf": "0", "preset": preset, "g": str(int(round(2 * fps)))}
        if bitrate:
            self.stream.bit_rate = int(bitrate)
            # rate control over about one second, as a live feed's encoder does
            self.stream.options.update({"maxrate": str(int(bitrate)), "bufsize": str(int(bitrate))})
        else:
            self.stream.options["crf"] = str(crf)
        self.stream.codec_context.time_base = 1 / self.rate
        self.frames = 0

    def write(self, image: np.ndarray) -> None:
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="bgr24")
        frame.pts = self.frames
        frame.time_base = 1 / self.rate
        for packet in self.stream.encode(frame):
            self.container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        if self.container is None:
            return
        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()
        self.container = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if exc[0] is not None and self.container is not None:
            self.container.close()  # leave the (partial) file to the caller's atomic cleanup
            self.container = None
            return False
        self.close()
        return False


def frame_times(path: str | Path) -> np.ndarray:
    """Presentation times [s] of every frame of a video's first video stream, in display order."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        times = [float(frame.pts * frame.time_base) for frame in container.decode(stream)]
    return np.sort(np.array(times))
