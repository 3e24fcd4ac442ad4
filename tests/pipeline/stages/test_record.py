"""The Rerun recorder writes every entity of the design's tree, with as many rows as were logged."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.stages.record import Recorder, rrd_rows
from pipeline.stages.results import VideoInfo
from tests.support import synthetic


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rec")
    rng = np.random.default_rng(1)
    trk = synthetic.track()
    t, ned, passages = synthetic.truth_path(trk)
    tel = synthetic.telemetry(t, ned, rng)
    estimates = synthetic.fake_estimates(t, ned)
    estimates["filter3_g"].rejected_time["gps"] = t[[40, 90, 91]]  # three samples the gate rejected
    estimates["filter3_g"].rejected["gps"] = 3
    clip = tmp / "clip.mp4"
    pts = synthetic.write_clip(clip)
    path = tmp / "racepath.rrd"
    rec = Recorder(path, run_id="test", origin=trk.origin)
    rec.log_track(trk)
    rec.log_telemetry(tel)
    flagged = (tel.gps.time > 10) & (tel.gps.time < 20)
    rec.log_gps(tel.gps, np.interp(tel.gps.time, tel.baro.time, -tel.baro.values[:, 0]), flagged)
    labels = [f"{g} lap {lap}" for lap, g in zip(passages.lap, passages.gate_id, strict=True)]
    rec.log_fixes(passages.time, passages.ned, labels)
    rec.log_truth(t, ned, passages.time, passages.ned, list(passages.gate_id))
    for est in estimates.values():
        rec.log_estimate(est, t, ned)
    video = VideoInfo(str(clip), video_offset=0.37, frame_pts=pts)
    rec.log_video(video)
    rec.log_detections(synthetic.detections(len(pts)), pts - 0.37)
    rec.log_guide(synthetic.detections(len(pts)), synthetic.detections(len(pts)), pts - 0.37)
    rec.log_passages(passages.time[:3], ["a", "b", "c"])
    rec.close()
    return path, rec, len(t), len(tel.gps.time), int(flagged.sum()), len(pts)


def test_rrd_holds_every_design_entity(recording):
    path, rec, *_ = recording
    rows = {k.lstrip("/"): v for k, v in rrd_rows(path).items()}
    for entity in ("video", "video/detections", "video/regions", "video/rejected", "video/passages", "world/gates/pylons", "world/gates/lines",
                   "world/gps/reliable", "world/gps/flagged", "world/fixes", "world/truth/path",
                   "world/filter3_g/path", "world/filter3_g/ellipse", "world/smoother1/position",
                   "telemetry/imu/acc", "telemetry/baro", "estimation/filter3/model_prob",
                   "estimation/filter2/s_k", "estimation/filter1/innovation/gps", "map/gates", "map/truth",
                   "map/smoother3_g", "map/gps", "estimation/filter3_g/rejected/gps"):
        assert entity in rows, entity


def test_rrd_row_counts_equal_what_was_logged(recording):
    path, rec, n_t, n_gps, n_flagged, n_frames = recording
    rows = {k.lstrip("/"): v for k, v in rrd_rows(path).items() if not k.startswith("/__")}
    logged = dict(rec.rows)
    assert {k: rows.get(k, 0) for k in logged} == logged
    # and the logged counts are the sizes of the inputs (style rows are the +1 static row)
    assert logged["world/truth/position"] == n_t + 1
    assert logged["world/filter1/position"] == n_t + 1
    assert logged["world/gps/flagged"] == n_flagged + 1
    assert logged["world/gps/reliable"] == n_gps - n_flagged + 1
    assert logged["video"] == n_frames + 1  # the asset + one frame reference per frame
    assert logged["video/detections"] == n_frames  # one partition per frame, empty ones clear the boxes
    assert logged["video/regions"] == logged["video/rejected"] == n_frames  # guided detection, the same way
    assert logged["estimation/filter3_g/rejected/gps"] == 3 + 1  # one row per rejected sample + the style


def test_unfinished_recording_leaves_no_file(tmp_path):
    path = tmp_path / "racepath.rrd"
    with pytest.raises(RuntimeError):
        with Recorder(path, run_id="x") as rec:
            rec.log_truth(np.arange(3.0), np.zeros((3, 3)))
            raise RuntimeError("stage failed")
    assert list(tmp_path.iterdir()) == []
