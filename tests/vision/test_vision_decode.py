"""Decoding: PTS -> telemetry time, bad files give clear errors, damaged frames are skipped and counted."""

from pathlib import Path

import av
import numpy as np
import pytest

from vision.decode import DecodeStats, VideoError, iter_frames, probe

FPS = 25
N = 30


def _write(path: Path, n=N, fps=FPS, size=(160, 96), faststart=False):
    out = av.open(str(path), "w", options={"movflags": "faststart"} if faststart else {})
    s = out.add_stream("libx264", rate=fps)
    s.width, s.height, s.pix_fmt = size[0], size[1], "yuv420p"
    s.options = {"bf": "0", "preset": "ultrafast", "g": "10"}
    rng = np.random.default_rng(0)
    for i in range(n):
        img = rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)  # noise: every packet is large
        img[:, : 4 * i % size[0]] = (0, 0, 255)
        for p in s.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
            out.mux(p)
    for p in s.encode():
        out.mux(p)
    out.close()
    return path


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("dec") / "clip.mp4")


def test_frame_time_is_pts_minus_video_offset(clip):
    frames = list(iter_frames(clip, video_offset=0.37))
    assert [f.index for f in frames] == list(range(N))
    pts = np.array([f.pts_time for f in frames])
    assert np.allclose(pts, np.arange(N) / FPS, atol=1e-6)
    assert np.allclose([f.time for f in frames], pts - 0.37, atol=1e-9)
    f = frames[0]
    assert f.y.shape == (96, 160) and f.u.shape == (48, 80) and f.v.shape == (48, 80)
    assert probe(clip).fps == pytest.approx(FPS)


def test_not_a_video_is_a_clear_error(tmp_path):
    bad = tmp_path / "notes.mp4"
    bad.write_text("these are telemetry notes, not a video\n" * 50)
    with pytest.raises(VideoError, match="notes.mp4: not a video"):
        list(iter_frames(bad))
    with pytest.raises(VideoError, match="no such file"):
        list(iter_frames(tmp_path / "missing.mp4"))


def test_truncated_mp4_without_index_is_named_as_such(clip, tmp_path):
    data = clip.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(VideoError, match="truncated MP4"):
        list(iter_frames(cut))


def test_truncated_faststart_mp4_decodes_what_is_there(tmp_path):
    full = _write(tmp_path / "fast.mp4", faststart=True)
    data = full.read_bytes()
    cut = tmp_path / "fastcut.mp4"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    stats = DecodeStats()
    frames = list(iter_frames(cut, stats=stats))
    assert 0 < len(frames) < N
    assert stats.frames_expected == N
    assert stats.frames_decoded == len(frames)
    assert np.all(np.diff([f.index for f in frames]) > 0)


def test_damaged_packets_are_skipped_and_counted(clip, tmp_path):
    data = bytearray(clip.read_bytes())
    rng = np.random.default_rng(1)
    start = data.find(b"mdat") + 8
    for frac in (0.3, 0.55, 0.8):
        off = start + int(frac * (len(data) - start - 2000))
        data[off : off + 300] = rng.integers(0, 256, 300, dtype=np.uint8).tobytes()
    bad = tmp_path / "damaged.mp4"
    bad.write_bytes(bytes(data))
    stats = DecodeStats()
    frames = list(iter_frames(bad, stats=stats))
    assert stats.frames_failed >= 1
    assert stats.frames_decoded == len(frames)
    assert stats.frames_decoded + stats.frames_failed <= N
    idx = [f.index for f in frames]
    assert len(set(idx)) == len(idx)  # a skipped frame is not replaced by a duplicate


@pytest.mark.parametrize("size", [(160, 90), (480, 270)])
def test_odd_chroma_height_decodes_to_the_full_planes_and_detects(tmp_path, size):
    """4:2:0 with an odd chroma height (270 / 2 = 135): the planes are ceil(h/2) rows, the last one kept."""
    from vision.detect import detect_blobs
    from vision.params import DetectorParams
    from vision.planes import planes_from_yuv

    path = _write(tmp_path / "odd.mp4", n=12, size=size)
    frames = list(iter_frames(path))
    assert len(frames) == 12
    f = frames[-1]
    w, h = size
    assert f.y.shape == (h, w) and f.u.shape == ((h + 1) // 2, w // 2) and f.v.shape == f.u.shape
    bar = (4 * 11 % w) // 2  # the red bar of the last frame, in chroma columns
    cr = f.v.astype(int)
    assert cr[:, : bar - 1].mean() > cr[:, bar + 1 :].mean() + 50  # red: Cr high, also on the odd last row
    assert cr[-1, : bar - 1].mean() > cr[-1, bar + 1 :].mean() + 50
    detect_blobs(planes_from_yuv(f.y, f.u, f.v, f.full_range), ["red", "blue"], DetectorParams(), None)
