"""Automatic video sync: the video's roll increments against the gyro of the log it was shot in."""

import json

import numpy as np
import pytest

from pipeline.io.telemetry import load_telemetry
from pipeline.io.track import load_track
from tests.support.vision_race import FIXTURES, race  # noqa: F401  (session fixture)
from vision.camera import Camera
from vision.clock_sync import SyncError, synchronise
from vision.decode import iter_frames
from vision.ego_rotation import roll_increments

LAP_END = 41.0  # s: the seed-1 race's second lap starts at ~41.7 s (passages.csv, G1 lap 2)


@pytest.fixture(scope="module")
def increments():
    """Roll increments of the high-g-turn clip (4 s, rolls of 250 deg/s) and its camera."""
    meta = json.loads((FIXTURES / "high_g_turn.json").read_text())
    cam = Camera.from_dict(meta["camera"])
    inc = roll_increments(iter_frames(FIXTURES / "high_g_turn.mp4"), (cam.K[0, 2], cam.K[1, 2]))
    return inc, cam, meta["video_offset"]


@pytest.fixture(scope="module")
def gyro(race):  # noqa: F811
    tel = load_telemetry(race / "telemetry.csv", load_track(race / "gates.yaml"))
    return tel.imu.time, tel.imu.values[:, 3:6]


def test_roll_increments_follow_the_rendered_body_rates(increments):
    inc, cam, _ = increments
    import pandas as pd

    poses = pd.read_csv(FIXTURES / "high_g_turn_poses.csv")
    rate = poses[["p", "q", "r"]].to_numpy() @ cam.rotation[:, 2]
    truth = -0.5 * (rate[:-1] + rate[1:]) * np.diff(poses["pts"].to_numpy())
    assert inc.ok.mean() > 0.95
    assert np.corrcoef(truth[inc.ok], inc.dtheta[inc.ok])[0, 1] > 0.98
    # a quarter of the clip rolls faster than 100 deg/s: the signal is large against the misfit
    assert np.sqrt(np.mean((truth - inc.dtheta)[inc.ok] ** 2)) < 0.15 * np.abs(truth).max()


@pytest.mark.parametrize("shift", [-3599.25, -600.0, 0.0, 600.5, 3541.37])
def test_offset_found_to_milliseconds_at_any_clock_shift(increments, gyro, shift):
    """The log holds one lap (no repeated manoeuvre); its clock is shifted by up to an hour."""
    inc, cam, offset = increments
    t, w = gyro
    lap1 = t < LAP_END
    res = synchronise(inc.t0, inc.t1, inc.dtheta, inc.ok, t[lap1] + shift, w[lap1], cam.rotation[:, 2])
    true = offset - shift
    assert abs(res.offset - true) < max(3 * res.sigma, 1e-3)
    assert abs(res.offset - true) < 0.004  # 1/8 frame at 30 fps
    assert 0 < res.sigma < 0.01 and res.correlation > 0.9


def test_a_repeated_lap_is_refused_not_guessed(increments, gyro):
    """Two laps of the same course: a 4 s clip fits both nearly equally well."""
    inc, cam, _ = increments
    t, w = gyro
    with pytest.raises(SyncError, match="two offsets"):
        synchronise(inc.t0, inc.t1, inc.dtheta, inc.ok, t, w, cam.rotation[:, 2])


def test_a_video_outside_the_log_is_refused(increments, gyro):
    """The log's second half (the clip was shot at 15-19 s), without a twin of the manoeuvre."""
    inc, cam, _ = increments
    t, w = gyro
    far = (t > 20.0) & (t < 55.0)  # lap 1 after the clip and lap 2 before its twin of the clip
    with pytest.raises(SyncError, match="does not match the gyro|two offsets"):
        synchronise(inc.t0, inc.t1, inc.dtheta, inc.ok, t[far], w[far], cam.rotation[:, 2])
