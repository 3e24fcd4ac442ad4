"""Real loggers' forms of a log (docs/telemetry.md: rows and stamps, long layout, missing sensors, cross-checks).

One simulated 1-lap race (clean GPS) is rewritten the way real loggers write it; each form either
loads into the same sensor series as the contract's wide table, or raises one RacepathError naming
the file, the column and the rows.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import RacepathError
from pipeline.io import unit_checks
from pipeline.io.sensor_specs import SensorSpecs
from pipeline.io.telemetry import load_telemetry, telemetry_from_frame
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import simulate_race
from pipeline.sim.scenario import parse_scenario
from pipeline.stages.estimate import build_problem, forward

SENSOR_COLS = {"imu": ["ax", "ay", "az", "p", "q", "r"], "ahrs": ["roll", "pitch", "yaw"], "baro": ["baro_alt"],
               "tas": ["tas"], "gps": ["gps_lat", "gps_lon", "gps_alt"]}


@pytest.fixture(scope="module")
def track():
    return load_track(default_track_path())


@pytest.fixture(scope="module")
def race(track):
    return simulate_race(track, parse_scenario({"gps": {"windows": []}}), seed=3, laps=1)


@pytest.fixture(scope="module")
def frame(race):
    return race.telemetry.reset_index(drop=True)


@pytest.fixture(scope="module")
def reference(frame, track):
    return telemetry_from_frame(frame, track)


def _same(a, b):
    for name in ("imu", "ahrs", "baro", "tas", "gps"):
        sa, sb = getattr(a, name), getattr(b, name)
        np.testing.assert_array_equal(sa.time, sb.time)
        np.testing.assert_array_equal(sa.values, sb.values)


def _rows_per_sensor(frame):
    parts = [frame.loc[frame[c].notna().all(axis=1), ["time", *c]] for c in SENSOR_COLS.values()]
    return pd.concat(parts, ignore_index=True).sort_values("time", kind="stable").reset_index(drop=True)


def test_one_row_per_sensor_message_sharing_stamps_loads_as_the_wide_table(frame, track, reference):
    rows = _rows_per_sensor(frame)
    assert rows["time"].duplicated().any()  # an IMU row, an AHRS row ... at one stamp
    _same(telemetry_from_frame(rows, track), reference)


def test_rows_written_late_by_less_than_a_second_are_put_in_time_order(frame, track, reference):
    idx = np.arange(len(frame))
    k = np.arange(10, len(frame) - 1, 37)
    idx[k], idx[k + 1] = idx[k + 1], idx[k]
    _same(telemetry_from_frame(frame.iloc[idx].reset_index(drop=True), track), reference)


def test_exact_duplicate_rows_are_one_sample(frame, track, reference):
    doubled = pd.concat([frame, frame.iloc[100:140]]).sort_values("time", kind="stable").reset_index(drop=True)
    _same(telemetry_from_frame(doubled, track), reference)


def test_a_jump_back_beyond_a_second_is_a_clock_reset_naming_the_row(frame, track):
    bad = frame.copy()
    bad.loc[500:, "time"] -= 5.0
    with pytest.raises(RacepathError, match=r"log.csv: column 'time' goes back by 4.9\d* s at rows 501, .*clock reset"):
        telemetry_from_frame(bad, track, "log.csv")


def test_two_values_of_one_column_at_one_stamp_raise_naming_both_rows(frame, track):
    bad = frame.copy()
    extra = bad.iloc[[200]].copy()
    extra["ax"] += 1.0
    bad = pd.concat([bad.iloc[:201], extra, bad.iloc[201:]], ignore_index=True)  # the clash is data row 202
    with pytest.raises(RacepathError, match=r"log.csv: column 'ax' has different values at the same stamp "
                                            r".*rows 201, 202"):
        telemetry_from_frame(bad, track, "log.csv")


def test_long_layout_time_channel_value_loads_as_the_wide_table(frame, track, reference, tmp_path):
    long = frame.melt(id_vars="time", var_name="channel", value_name="value").dropna()
    path = tmp_path / "long.csv"
    long.sample(frac=1.0, random_state=0).to_csv(path, index=False)  # any row order
    _same(load_telemetry(path, track), reference)


def test_long_layout_goes_through_a_column_map_by_channel_name(frame, track, reference, tmp_path):
    long = frame.melt(id_vars="time", var_name="channel", value_name="value").dropna()
    long["channel"] = long["channel"].replace({"tas": "TAS_kt"})
    long.loc[long["channel"] == "TAS_kt", "value"] /= 1852.0 / 3600.0
    path = tmp_path / "long.csv"
    long.to_csv(path, index=False)
    tel = load_telemetry(path, track, columns={"columns": {"tas": {"column": "TAS_kt", "unit": "kt"}}})
    np.testing.assert_allclose(tel.tas.values, reference.tas.values, rtol=1e-12)


def test_a_log_without_pitot_or_baro_loads_and_the_gnss_height_is_its_altitude(frame, track, reference):
    tel = telemetry_from_frame(frame.drop(columns=["tas", "baro_alt"]), track)
    assert len(tel.tas) == 0 and not tel.has("tas") and not tel.has("baro") and tel.altitude == "gps_alt"
    np.testing.assert_array_equal(tel.baro.time, reference.gps.time)
    np.testing.assert_allclose(tel.baro.values[:, 0], frame["gps_alt"].dropna() - track.origin.alt)
    assert "tas" not in tel.to_frame().columns and "baro_alt" not in tel.to_frame().columns


def test_no_altitude_at_all_and_a_partial_sensor_each_raise_their_message(frame, track):
    with pytest.raises(RacepathError, match=r"x.csv: no altitude: the log has neither 'baro_alt'"):
        telemetry_from_frame(frame.drop(columns=["baro_alt", "gps_alt"]), track, "x.csv")
    with pytest.raises(RacepathError, match=r"x.csv: sensor 'ahrs' has column\(s\) roll, pitch but not yaw"):
        telemetry_from_frame(frame.drop(columns=["yaw"]), track, "x.csv")


def _cut(tel, seconds):
    return tel.between(tel.start, tel.start + seconds)


@pytest.mark.parametrize("drop", [["tas"], ["baro_alt"]], ids=["no_pitot", "no_baro"])
def test_filter_runs_without_pitot_or_baro_and_stays_on_the_truth(frame, track, race, drop):
    tel = _cut(telemetry_from_frame(frame.drop(columns=drop), track), 10.0)
    problem = build_problem(tel, None, SensorSpecs(), "robust")
    assert {s.name for s in problem.streams} == ({"ahrs", "baro", "gps"} if drop == ["tas"] else
                                                 {"ahrs", "tas", "baro", "gps"})
    res = forward(problem, "ukf")
    x = np.asarray(res.x)
    assert np.isfinite(x).all()
    truth = race.truth
    err = [np.interp(res.time, truth["time"], truth[c]) - x[:, k] for k, c in ((7, "x_E"), (8, "y_E"))]
    assert np.sqrt(np.mean(err[0] ** 2 + err[1] ** 2)) < 5.0  # GPS 2 m noise: metres, not tens


def test_without_ahrs_the_filter_takes_its_attitude_from_imu_and_gps_and_stays_on_the_truth(frame, track, race):
    tel = _cut(telemetry_from_frame(frame.drop(columns=["roll", "pitch", "yaw"]), track, "x.csv"), 12.0)
    problem = build_problem(tel, None, SensorSpecs(), "robust")
    assert "ahrs" not in {s.name for s in problem.streams}
    truth = race.truth
    true_yaw = np.interp(tel.imu.time[0], truth["time"], np.unwrap(
        np.arctan2(2 * (truth["e0"] * truth["e3"] + truth["e1"] * truth["e2"]),
                   1 - 2 * (truth["e2"] ** 2 + truth["e3"] ** 2))))
    from estimation import model
    e = problem.x0[model.QUAT]
    yaw0 = np.arctan2(2 * (e[0] * e[3] + e[1] * e[2]), 1 - 2 * (e[2] ** 2 + e[3] ** 2))
    assert abs(np.degrees(np.angle(np.exp(1j * (yaw0 - true_yaw))))) < 10.0  # the course, within the prior
    res = forward(problem, "ukf")
    x = np.asarray(res.x)
    assert np.isfinite(x).all()
    err = [np.interp(res.time, truth["time"], truth[c]) - x[:, k] for k, c in ((7, "x_E"), (8, "y_E"))]
    assert np.sqrt(np.mean(err[0] ** 2 + err[1] ** 2)) < 5.0


def test_without_ahrs_a_video_run_is_refused_before_the_vision(frame, track):
    from pipeline.stages.estimate import require_attitude

    tel = telemetry_from_frame(frame.drop(columns=["roll", "pitch", "yaw"]), track, "x.csv")
    with pytest.raises(RacepathError, match=r"x.csv: no AHRS .*the vision needs its attitude"):
        require_attitude(tel)


def test_gps_latency_spec_moves_the_fixes_back_to_their_measurement_time(reference):
    tel = _cut(reference, 6.0)
    a = build_problem(tel, None, SensorSpecs(), "robust")
    b = build_problem(tel, None, SensorSpecs(gps_latency=0.2), "robust")
    ga, gb = (next(s for s in p.streams if s.name == "gps") for p in (a, b))
    np.testing.assert_allclose(gb.times, ga.times - 0.2)


# ---- cross-checks (pipeline.io.unit_checks) ----------------------------------------------------------------


def test_airspeed_in_knots_is_caught_against_the_gps(frame, track):
    bad = frame.copy()
    bad["tas"] *= 3600.0 / 1852.0  # 85 m/s -> 165 "m/s": inside the 200 m/s range check
    with pytest.raises(RacepathError, match=r"x.csv: column 'tas': .*airspeed of 0.5\d* x .*looks like kt"):
        telemetry_from_frame(bad, track, "x.csv")


def test_baro_above_sea_level_is_caught_against_the_gnss_height(frame, track):
    bad = frame.copy()
    bad["baro_alt"] += 250.0
    with pytest.raises(RacepathError, match=r"x.csv: column 'baro_alt' lies \+25\d m from the GNSS height"):
        telemetry_from_frame(bad, track, "x.csv")


def _gentle_flight(n=1500, rate=50.0):
    """Euler angles of gentle turns (< 20 deg/s) and the body rates that produce them."""
    t = np.arange(n) / rate
    phi, theta, psi = 0.4 * np.sin(0.5 * t), 0.1 * np.sin(0.3 * t), 0.2 * t
    dphi, dtheta, dpsi = 0.2 * np.cos(0.5 * t), 0.03 * np.cos(0.3 * t), np.full(n, 0.2)
    p = dphi - dpsi * np.sin(theta)
    q = dtheta * np.cos(phi) + dpsi * np.sin(phi) * np.cos(theta)
    r = -dtheta * np.sin(phi) + dpsi * np.cos(phi) * np.cos(theta)
    return t, np.column_stack([p, q, r]), np.column_stack([phi, theta, psi])


def test_gyro_in_deg_per_s_of_a_gentle_flight_and_flu_axes_are_caught_against_the_ahrs():
    t, gyro, euler = _gentle_flight()
    assert np.degrees(np.abs(gyro)).max() < np.radians(2000.0)  # the range check cannot see it
    unit_checks.check_gyro("x.csv", t, gyro, t, euler)  # right units: silent
    with pytest.raises(RacepathError, match=r"x.csv: column 'p': the AHRS turns 0.017\d* x .*deg/s"):
        unit_checks.check_gyro("x.csv", t, np.degrees(gyro), t, euler)
    with pytest.raises(RacepathError, match=r"column 'r' turns the other way .*FLU"):
        unit_checks.check_gyro("x.csv", t, gyro * [1, 1, -1], t, euler)


def test_the_cross_checks_accept_a_paper_like_race_with_jammed_gps(track):
    race = simulate_race(track, seed=2, laps=1)  # 50-200 m GPS offsets in a window: no false unit alarm
    telemetry_from_frame(race.telemetry, track)


def test_an_imu_dropout_beyond_a_second_is_one_clear_error_and_a_short_one_runs(frame, track):
    t = frame["time"]
    short = telemetry_from_frame(frame[~((t > 4.0) & (t < 4.5))], track, "x.csv")
    build_problem(_cut(short, 8.0), None, SensorSpecs(), "robust")  # 0.5 s: bridged (2.2 m RMSE measured)
    long = telemetry_from_frame(frame[~((t > 4.0) & (t < 6.0))], track, "x.csv")
    with pytest.raises(RacepathError, match=r"x.csv: the IMU has 1 gap\(s\) longer than 1 s, the longest 2.0\d s "
                                            r"from t = 4.0\d* to 6.0\d* s"):
        build_problem(long, None, SensorSpecs(), "robust")


def test_a_log_with_dropouts_is_estimated_in_pieces_between_them_without_nan(frame, track, race):
    from pipeline.stages.results import VARIANT_BY_KEY
    from pipeline.stages.segments import estimate_pieces, graph_gap, segments

    t = frame["time"]
    cut = frame[(t <= 16.0) & ~((t > 4.0) & (t < 4.5)) & ~((t > 9.0) & (t < 11.0))]  # 0.5 s and 2 s dropouts
    tel = telemetry_from_frame(cut, track)
    assert len(segments(tel)) == 2 and len(segments(tel, graph_gap(tel))) == 3  # filters bridge 0.5 s, Smoother 4 not
    out = estimate_pieces(tel, None, SensorSpecs(), "robust", [VARIANT_BY_KEY["filter1"], VARIANT_BY_KEY["smoother4"]])
    truth = race.truth
    for est in out.values():
        assert np.isfinite(est.x).all() and np.isfinite(est.P_pos).all()
        assert not ((est.time > 9.0) & (est.time < 11.0)).any()
        e = [np.interp(est.time, truth["time"], truth[c]) - est.x[:, k] for k, c in ((7, "x_E"), (8, "y_E"))]
        assert np.sqrt(np.mean(e[0] ** 2 + e[1] ** 2)) < 5.0


def test_a_sample_and_hold_logger_gives_each_sensor_its_own_samples_back(frame, track, reference):
    imu = frame["ax"].notna()
    held = frame.ffill()[imu].reset_index(drop=True)  # every row filled with each sensor's last sample
    assert held["gps_lat"].notna().mean() > 0.99  # a fix on every row after the first
    tel = telemetry_from_frame(held, track)
    for name in ("imu", "ahrs", "baro", "tas", "gps"):
        assert len(getattr(tel, name)) == len(getattr(reference, name)), name
    lag = tel.gps.time - reference.gps.time  # each fix on the first IMU row at or after it
    assert (lag >= 0).all() and (lag < reference.imu.median_dt).all()
    np.testing.assert_array_equal(tel.gps.values, reference.gps.values)


def test_without_ahrs_smoother4_alone_is_one_clear_error(frame, track):
    from pipeline.stages.results import VARIANT_BY_KEY
    from pipeline.stages.segments import estimate_pieces

    tel = _cut(telemetry_from_frame(frame.drop(columns=["roll", "pitch", "yaw"]), track, "x.csv"), 8.0)
    with pytest.raises(RacepathError, match=r"x.csv: no variant could be estimated"):
        estimate_pieces(tel, None, SensorSpecs(), "robust", [VARIANT_BY_KEY["smoother4"]])
