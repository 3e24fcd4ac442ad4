"""A time column in the wrong unit and a log too short to estimate are refused at load, naming the file."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import RacepathError
from pipeline.io.telemetry import IMU_RATE_MAX, IMU_RATE_MIN, telemetry_from_frame
from pipeline.io.track import default_track_path, load_track

TRACK = load_track(default_track_path())


def _log(t: np.ndarray) -> pd.DataFrame:
    """Level flight heading north sampled at ``t``, every sensor on every row (GPS every 10th)."""
    frame = pd.DataFrame({"time": t, "ax": 0.0, "ay": 0.0, "az": -9.8, "p": 0.0, "q": 0.0, "r": 0.0,
                          "roll": 0.0, "pitch": 0.0, "yaw": 0.0, "baro_alt": 20.0, "tas": 80.0,
                          "gps_lat": TRACK.origin.lat + 1e-7 * np.arange(len(t)), "gps_lon": TRACK.origin.lon})
    frame.loc[np.arange(len(t)) % 10 != 0, ["gps_lat", "gps_lon"]] = np.nan
    return frame


@pytest.mark.parametrize("scale,what", [(1e3, "milliseconds or microseconds read as seconds"),
                                        (1e6, "milliseconds or microseconds read as seconds"),
                                        (1e-3, "seconds read as ms or us")])
def test_time_in_another_unit_gives_an_imu_rate_no_flight_imu_has(scale, what):
    """Before: a log in ms read as s loaded (IMU at 0.05 Hz over 7000 s) and the UKF failed with
    ``internal error: FloatingPointError: ukf: non-finite state``."""
    t = np.arange(400) / 50.0 * scale
    with pytest.raises(RacepathError, match=rf"log\.csv: column 'time': the IMU samples at .* Hz.*{what}"):
        telemetry_from_frame(_log(t), TRACK, "log.csv")


@pytest.mark.parametrize("rate", [1.001 * IMU_RATE_MIN, 50.0, 1000.0, 0.999 * IMU_RATE_MAX])
def test_every_flight_imu_rate_loads(rate):
    t = np.arange(400) / rate
    assert telemetry_from_frame(_log(t), TRACK, "log.csv").imu.rate == pytest.approx(rate)


def test_a_log_of_three_rows_is_refused_at_load():
    """Before: a 3-row log loaded and was rejected only after the vision stage."""
    with pytest.raises(RacepathError, match=r"log\.csv: sensor 'gps' has 1 sample \(row 1\)"):
        telemetry_from_frame(_log(np.arange(3) / 50.0), TRACK, "log.csv")
