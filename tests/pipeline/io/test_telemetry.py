"""Telemetry contract: loading, per-sensor split, GPS in NED, column maps, validation, CLI.

The fixture is a small synthetic log made here (4 s: IMU and AHRS at 50 Hz, baro at
25 Hz, TAS at 10 Hz, GPS at 5 Hz) of a plausible banked flight heading north.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml

from pipeline.cli import main as cli_main
from pipeline.errors import RacepathError
from pipeline.io.columns import parse_column_map
from pipeline.io.telemetry import (
    COLUMNS,
    load_telemetry,
    telemetry_from_frame,
    write_telemetry,
)
from pipeline.io.track import default_track_path, load_track

GRAVITY = 9.80665
KNOT = 1852.0 / 3600.0
FOOT = 0.3048
RATES = {"imu": 50.0, "ahrs": 50.0, "baro": 25.0, "tas": 10.0, "gps": 5.0}
# Unit conversions are <= 3 floating-point operations: relative error ~1e-15. 1e-12 leaves
# three orders of margin; a wrong factor, sign or offset misses by many orders.
RTOL, ATOL = 1e-12, 1e-12


@pytest.fixture(scope="module")
def track():
    return load_track(default_track_path())


def _every(n, k):
    return np.arange(n) % k == 0


@pytest.fixture(scope="module")
def flight(track):
    """(contract frame, true NED of the GPS rows) of 4 s of banked flight."""
    rng = np.random.default_rng(7)
    t = np.arange(200) / 50.0
    n = len(t)
    roll = 1.2 * np.sin(t)  # up to 69 deg of bank
    frame = pd.DataFrame(
        {
            "time": t,
            "ax": rng.normal(0.0, 0.5, n),
            "ay": rng.normal(0.0, 0.5, n),
            "az": -GRAVITY / np.cos(roll) + rng.normal(0.0, 0.5, n),  # level turn: n = 1 / cos(roll)
            "p": 1.2 * np.cos(t),
            "q": rng.normal(0.0, 0.05, n),
            "r": 0.3 + rng.normal(0.0, 0.05, n),
            "roll": roll,
            "pitch": 0.1 * np.cos(t),
            "yaw": 0.3 * t,
        }
    )
    frame["baro_alt"] = np.where(_every(n, 2), 40.0 + rng.normal(0.0, 0.3, n), np.nan)
    frame["tas"] = np.where(_every(n, 5), 80.0 + rng.normal(0.0, 0.5, n), np.nan)
    gps = _every(n, 10)
    ned = np.column_stack([80.0 * t, 300.0 + 5.0 * np.sin(t), np.full(n, -40.0)])
    lla = track.origin.to_geodetic(ned)
    for k, c in enumerate(("gps_lat", "gps_lon", "gps_alt")):
        frame[c] = np.where(gps, lla[:, k], np.nan)
    frame["gps_sats"] = np.where(gps, rng.integers(6, 15, n).astype(float), np.nan)
    frame["gps_hdop"] = np.where(gps, rng.uniform(0.6, 2.0, n), np.nan)
    return frame, ned[gps]


@pytest.fixture(scope="module")
def frame(flight):
    return flight[0]


def test_sensors_get_their_own_stamps_and_rates(frame, track):
    tel = telemetry_from_frame(frame, track)
    for name, series in tel.sensors().items():
        first = SENSOR_FIRST_COLUMN[name]
        rows = frame[first].notna().to_numpy()
        assert np.array_equal(series.time, frame["time"].to_numpy()[rows])
        assert series.rate == pytest.approx(RATES[name], rel=1e-9)
    assert tel.imu.values.shape == (200, 6)
    assert np.array_equal(tel.imu.values, frame[["ax", "ay", "az", "p", "q", "r"]].to_numpy())
    assert tel.gps.names == ("north", "east")
    assert tel.gps_raw.names == ("gps_lat", "gps_lon", "gps_alt", "gps_sats", "gps_hdop")


SENSOR_FIRST_COLUMN = {"imu": "ax", "ahrs": "roll", "baro": "baro_alt", "tas": "tas", "gps": "gps_lat"}


def test_gps_is_converted_to_local_ned_through_the_track_origin_to_a_millimetre(flight, track):
    frame, ned = flight
    tel = telemetry_from_frame(frame, track)
    assert np.max(np.abs(tel.gps.values - ned[:, :2])) < 1e-3
    assert np.array_equal(tel.gps_lla, frame[["gps_lat", "gps_lon", "gps_alt"]].dropna().to_numpy())


def test_gps_without_altitude_uses_the_origin_altitude_and_reports_nan_alt(flight, track):
    frame, ned = flight
    tel = telemetry_from_frame(frame.drop(columns=["gps_alt", "gps_sats", "gps_hdop"]), track)
    # 40 m of altitude error moves north/east by ~ 40 m * 300 m / 6.4e6 m: far below a GPS's noise
    assert np.max(np.abs(tel.gps.values - ned[:, :2])) < 0.01
    assert tel.gps_raw.names == ("gps_lat", "gps_lon") and np.isnan(tel.gps_lla[:, 2]).all()


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_written_file_loads_back_to_the_same_frame(frame, track, tmp_path, suffix):
    path = tmp_path / f"telemetry{suffix}"
    write_telemetry(frame, path)
    tel = load_telemetry(path, track)
    pd.testing.assert_frame_equal(tel.to_frame(), frame[list(COLUMNS)], check_exact=True)


def test_csv_parquet_csv_round_trip_is_exact(frame, track, tmp_path):
    write_telemetry(frame, tmp_path / "a.csv")
    first = load_telemetry(tmp_path / "a.csv", track)
    write_telemetry(first, tmp_path / "b.parquet")
    second = load_telemetry(tmp_path / "b.parquet", track)
    write_telemetry(second, tmp_path / "c.csv")
    third = load_telemetry(tmp_path / "c.csv", track)
    for a, b in ((first, second), (second, third)):
        for name in ("imu", "ahrs", "baro", "tas", "gps", "gps_raw"):
            sa, sb = getattr(a, name), getattr(b, name)
            assert np.array_equal(sa.time, sb.time) and np.array_equal(sa.values, sb.values)


def _logger_frame(frame: pd.DataFrame) -> pd.DataFrame:
    """The same flight as another logger writes it: ms, degrees, g, knots, feet MSL, own names."""
    return pd.DataFrame(
        {
            "Time_ms": np.round(frame["time"] * 1000.0).astype(np.int64),
            "AccX_g": frame["ax"] / GRAVITY,
            "AccY_g": frame["ay"] / GRAVITY,
            "Nz": -frame["az"] / GRAVITY,  # vertical load factor, +1 in level flight
            "RollRate": np.degrees(frame["p"]),
            "PitchRate": np.degrees(frame["q"]),
            "YawRate": np.degrees(frame["r"]),
            "Roll": np.degrees(frame["roll"]),
            "Pitch": np.degrees(frame["pitch"]),
            "Heading": np.degrees(frame["yaw"]),
            "Alt_ft": (frame["baro_alt"] + 12.0) / FOOT,  # logger reads above sea level, origin is 12 m up
            "TAS_kt": frame["tas"] / KNOT,
            "Lat": frame["gps_lat"],
            "Lon": frame["gps_lon"],
            "GpsAlt_ft": frame["gps_alt"] / FOOT,
            "NumSV": frame["gps_sats"],
            "HDOP": frame["gps_hdop"],
            "Oil_T": 85.0,  # a column the contract does not know is ignored
        }
    )


LOGGER_MAP = {
    "description": "ACME race logger v2",
    "columns": {
        "time": {"column": "Time_ms", "unit": "ms"},
        "ax": {"column": "AccX_g", "unit": "g"},
        "ay": {"column": "AccY_g", "unit": "g"},
        "az": {"column": "Nz", "scale": -GRAVITY},
        "p": {"column": "RollRate", "unit": "deg/s"},
        "q": {"column": "PitchRate", "unit": "deg/s"},
        "r": {"column": "YawRate", "unit": "deg/s"},
        "roll": {"column": "Roll", "unit": "deg"},
        "pitch": {"column": "Pitch", "unit": "deg"},
        "yaw": {"column": "Heading", "unit": "deg"},
        "baro_alt": {"column": "Alt_ft", "unit": "ft", "offset": -12.0},
        "tas": {"column": "TAS_kt", "unit": "kt"},
        "gps_lat": "Lat",
        "gps_lon": "Lon",
        "gps_alt": {"column": "GpsAlt_ft", "unit": "ft"},
        "gps_sats": "NumSV",
        "gps_hdop": "HDOP",
    },
}


def _assert_same_telemetry(a, b):
    for name in ("imu", "ahrs", "baro", "tas", "gps", "gps_raw"):
        sa, sb = getattr(a, name), getattr(b, name)
        assert sa.names == sb.names
        np.testing.assert_allclose(sa.time, sb.time, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(sa.values, sb.values, rtol=RTOL, atol=ATOL, err_msg=name)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_column_mapped_logger_file_equals_the_native_contract_file(frame, track, tmp_path, suffix):
    native = tmp_path / f"native{suffix}"
    write_telemetry(frame, native)
    logger = tmp_path / f"logger{suffix}"
    raw = _logger_frame(frame)
    raw.to_csv(logger, index=False) if suffix == ".csv" else raw.to_parquet(logger, index=False)
    map_path = tmp_path / "acme.yaml"
    map_path.write_text(yaml.safe_dump(LOGGER_MAP, sort_keys=False))
    mapped = load_telemetry(logger, track, columns=map_path)
    _assert_same_telemetry(mapped, load_telemetry(native, track))
    _assert_same_telemetry(load_telemetry(logger, track, columns=LOGGER_MAP), mapped)  # a dict works too


def test_column_map_reads_semicolon_decimal_comma_csv_with_time_in_microseconds(frame, track, tmp_path):
    raw = frame.copy()
    raw["time"] = np.round(raw["time"] * 1e6).astype(np.int64)
    path = tmp_path / "european.csv"
    path.write_text("# exported by a logger\n" + raw.to_csv(index=False, sep=";", decimal=","))
    column_map = {"columns": {"time": {"unit": "us"}}, "csv": {"delimiter": ";", "decimal": ",", "comment": "#"}}
    _assert_same_telemetry(load_telemetry(path, track, columns=column_map), telemetry_from_frame(frame, track))


INVALID_MAPS = [
    ({"columns": {"roll": {"column": "Roll", "unit": "grad"}}}, r"columns.roll: unknown unit 'grad' for angle"),
    ({"columns": {"tas": {"column": "TAS", "unit": "deg"}}}, r"columns.tas: unknown unit 'deg' for speed"),
    ({"columns": {"roll": {"column": "Roll", "scael": 2}}}, r"columns.roll: unknown key 'scael'"),
    ({"columns": {"speed": "TAS"}}, r"columns: unknown target column 'speed'"),
    ({"columns": {"az": {"column": "Nz", "scale": "-g"}}}, r"columns.az: key 'scale' must be a finite number"),
    ({"columns": {"az": {"column": "Nz", "scale": 0}}}, r"columns.az: key 'scale' must not be 0"),
    ({"columns": {"time": {"unit": "min"}}}, r"columns.time: unknown unit 'min' for time .*s, ms, us"),
    ({"columns": {"time": "t"}, "delimiter": ";"}, r"top level: unknown key 'delimiter'"),
    ({"columns": {"time": "t"}, "csv": {"sep": ";"}}, r"csv: unknown key 'sep'"),
    ({"columns": {}}, r"top level: key 'columns' must be a non-empty mapping"),
]


@pytest.mark.parametrize(("column_map", "message"), INVALID_MAPS, ids=[m for _, m in INVALID_MAPS])
def test_invalid_column_map_names_the_key(tmp_path, column_map, message):
    path = tmp_path / "map.yaml"
    path.write_text(yaml.safe_dump(column_map))
    with pytest.raises(RacepathError, match=f"map.yaml: {message}"):
        parse_column_map(yaml.safe_load(path.read_text()), str(path))


def test_mapped_source_column_missing_from_the_file_names_both_columns(frame, track, tmp_path):
    path = tmp_path / "logger.csv"
    _logger_frame(frame).drop(columns=["TAS_kt"]).to_csv(path, index=False)
    with pytest.raises(RacepathError, match=r"logger.csv: column 'TAS_kt' \(mapped to 'tas' by <column map>\) not"):
        load_telemetry(path, track, columns=LOGGER_MAP)


def _set(column, row, value):
    def mutate(f):
        f[column] = f[column].astype(object) if isinstance(value, str) else f[column]
        f.loc[row, column] = value

    return mutate


def _duplicate_time(f):
    f.loc[31, "time"] = f.loc[30, "time"]  # two IMU samples at one stamp: two values of each column


def _clock_reset(f):
    f.loc[51:, "time"] -= 2.0


def _scaled(column, factor):
    def mutate(f):
        f[column] = f[column] * factor

    return mutate


def _swap_lat_lon(f):
    f[["gps_lat", "gps_lon"]] = f[["gps_lon", "gps_lat"]].to_numpy()


INVALID_TELEMETRY = [
    ("missing_column", lambda f: f.pop("ax"), r"missing required column 'ax'"),
    ("time_goes_back", _clock_reset, r"column 'time' goes back by 1.98 s at rows 52, .*\(first: -0.98 s after 1 s\)"),
    ("duplicated_stamp", _duplicate_time, r"column 'ax' has different values at the same stamp 0.6 s \(rows 31, 32"),
    ("empty_time", _set("time", 7, np.nan), r"column 'time' is empty at row 8"),
    ("all_nan_sensor", _set(["ax", "ay", "az", "p", "q", "r"], slice(None), np.nan), r"sensor 'imu' has no samples"),
    ("incomplete_imu_row", _set("q", 12, np.nan), r"sensor 'imu' incomplete at row 13: .* but q empty"),
    ("gps_lon_without_lat", _set("gps_lat", 20, np.nan), r"sensor 'gps' incomplete at row 21"),
    ("non_numeric", _set("ax", 9, "1.2.3"), r"column 'ax': non-numeric value '1.2.3' at row 10"),
    ("infinite", _set("p", 4, np.inf), r"column 'p': value inf is not finite at row 5"),
    ("roll_in_degrees", _scaled("roll", 180 / np.pi), r"column 'roll' = .* looks like degrees"),
    ("pitch_in_degrees", _scaled("pitch", 180 / np.pi), r"column 'pitch' = .* looks like degrees"),
    ("yaw_in_degrees", _scaled("yaw", 180 / np.pi), r"column 'yaw' = .* looks like degrees"),
    ("rates_in_deg_per_s", _scaled("p", 180 / np.pi), r"column 'p' = .* looks like deg/s"),
    ("force_in_g", lambda f: f.update(f[["ax", "ay", "az"]] / GRAVITY), r"looks like units of g"),
    ("load_factor_sign", _scaled("az", -1.0), r"column 'az': median .* positive.* scale -9.80665"),
    ("load_factor_in_g", _scaled("az", -1.0 / GRAVITY), r"column 'az': median 1.\d+ is positive.* scale -9.80665"),
    ("tas_in_km_per_h", _scaled("tas", 3.6), r"column 'tas' = 285.5\d* at rows 1, 6, .* \(km/h or kt\?"),
    ("lat_in_degE7", _scaled("gps_lat", 1e7), r"column 'gps_lat' = 2.445\d*e\+08 at rows 1, 11, .*degE7"),
    ("lat_lon_swapped", _swap_lat_lon, r"GPS \d+ km from the track origin .* swapped lat/lon"),
]


@pytest.mark.parametrize(
    ("mutate", "message"), [c[1:] for c in INVALID_TELEMETRY], ids=[c[0] for c in INVALID_TELEMETRY]
)
def test_each_invalid_telemetry_file_raises_its_own_message_naming_file_column_and_row(
    frame, track, tmp_path, mutate, message
):
    bad = frame.copy()
    mutate(bad)
    path = tmp_path / "bad.csv"
    bad.to_csv(path, index=False)
    with pytest.raises(RacepathError, match=message) as info:
        load_telemetry(path, track)
    assert str(info.value).startswith(f"{path}: ")


def test_row_numbers_in_messages_count_data_rows_so_row_k_is_csv_line_k_plus_1(frame, track, tmp_path):
    bad = frame.copy()
    bad["ax"] = bad["ax"].astype(object)
    bad.loc[9, "ax"] = "oops"
    path = tmp_path / "bad.csv"
    bad.to_csv(path, index=False)
    with pytest.raises(RacepathError, match=r"at row 10$"):
        load_telemetry(path, track)
    assert path.read_text().splitlines()[10].split(",")[1] == "oops"


def test_writer_refuses_an_invalid_frame_and_leaves_no_file(frame, tmp_path):
    bad = frame.copy()
    bad["roll"] = np.degrees(bad["roll"])
    with pytest.raises(RacepathError, match="looks like degrees"):
        write_telemetry(bad, tmp_path / "out.csv")
    with pytest.raises(RacepathError, match=r"'wind' are not in the telemetry contract"):
        write_telemetry(frame.assign(wind=1.0), tmp_path / "out.parquet")
    assert list(tmp_path.iterdir()) == []


def test_gps_outage_shows_as_one_gap_of_its_length(frame, track):
    outage = frame.copy()
    jammed = (outage["time"] > 1.0) & (outage["time"] < 2.5)  # drops the fixes at 1.2 ... 2.4 s
    outage.loc[jammed, ["gps_lat", "gps_lon", "gps_alt", "gps_sats", "gps_hdop"]] = np.nan
    gps = telemetry_from_frame(outage, track).gps
    gaps = gps.gaps()
    assert gaps.shape == (1, 2) and np.allclose(gaps[0], [1.0, 2.6])
    assert gps.rate == pytest.approx(5.0) and len(telemetry_from_frame(outage, track).imu.gaps()) == 0


def test_telemetry_cli_prints_rates_and_exits_zero(frame, tmp_path, capsys):
    path = tmp_path / "t.parquet"
    write_telemetry(frame, path)
    assert cli_main(["telemetry", str(path)]) == 0
    out = capsys.readouterr().out
    for sensor, rate in RATES.items():
        line = next(line for line in out.splitlines() if line.startswith(sensor))
        assert f"{rate:.2f}" in line.split()


def test_telemetry_cli_with_column_map_file(frame, tmp_path, capsys):
    logger = tmp_path / "acme.csv"
    _logger_frame(frame).to_csv(logger, index=False)
    map_path = tmp_path / "acme.yaml"
    map_path.write_text(yaml.safe_dump(LOGGER_MAP))
    assert cli_main(["telemetry", str(logger), "--columns", str(map_path), "--gates", str(default_track_path())]) == 0
    assert "roll" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "no such file"),
        ("time,ax\n0,1\n", "missing required columns"),
        ("", "cannot read as csv"),
    ],
)
def test_telemetry_cli_bad_input_is_one_line_exit_2_without_traceback(tmp_path, capsys, content, message):
    path = tmp_path / "log.csv"
    if content is not None:
        path.write_text(content)
    assert cli_main(["telemetry", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("racepath telemetry: error: ") and message in err


def test_telemetry_cli_bad_column_map_is_one_line(frame, tmp_path, capsys):
    path = tmp_path / "t.csv"
    write_telemetry(frame, path)
    map_path = tmp_path / "map.yaml"
    map_path.write_text("columns:\n  roll: {column: Roll, unit: grad}\n")
    assert cli_main(["telemetry", str(path), "--columns", str(map_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "map.yaml: columns.roll: unknown unit 'grad'" in err


def test_parquet_durations_are_read_as_seconds_and_datetimes_are_refused(frame, track, tmp_path):
    durations = frame.assign(time=pd.to_timedelta(frame["time"], unit="s"))
    durations.to_parquet(tmp_path / "d.parquet")
    _assert_same_telemetry(load_telemetry(tmp_path / "d.parquet", track), telemetry_from_frame(frame, track))
    stamps = frame.assign(time=pd.Timestamp("2026-12-14 12:00") + pd.to_timedelta(frame["time"], unit="s"))
    stamps.to_parquet(tmp_path / "s.parquet")
    with pytest.raises(RacepathError, match=r"s.parquet: column 'time': date-time values"):
        load_telemetry(tmp_path / "s.parquet", track)


def test_gzipped_csv_loads_like_the_plain_one(frame, track, tmp_path):
    frame.to_csv(tmp_path / "t.csv.gz", index=False)
    _assert_same_telemetry(load_telemetry(tmp_path / "t.csv.gz", track), telemetry_from_frame(frame, track))


def test_the_column_map_example_in_the_docs_is_valid_and_matches_the_tested_map():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[3] / "docs" / "telemetry.md").read_text()
    example = yaml.safe_load(re.search(r"```yaml\n(.*?)```", text, re.S).group(1))
    parsed = parse_column_map(example, "docs/telemetry.md")
    assert parsed.specs == parse_column_map(LOGGER_MAP).specs
    assert parsed.csv_options == {"sep": ";", "decimal": ",", "comment": "#", "skiprows": 0}


def test_degE7_integer_positions_map_to_degrees_within_their_half_unit_rounding(frame, track, tmp_path):
    raw = frame.copy()
    for c in ("gps_lat", "gps_lon"):
        raw[c] = np.round(raw[c] * 1e7).astype("Int64")  # MAVLink-style integers, empty where no fix
    raw.to_parquet(tmp_path / "px4.parquet")
    column_map = {"columns": {"gps_lat": {"unit": "degE7"}, "gps_lon": {"unit": "degE7"}}}
    tel = load_telemetry(tmp_path / "px4.parquet", track, columns=column_map)
    truth = telemetry_from_frame(frame, track)
    assert np.max(np.abs(tel.gps_lla[:, :2] - truth.gps_lla[:, :2])) <= 0.5e-7 + 1e-12
    assert np.max(np.abs(tel.gps.values - truth.gps.values)) < 5.6e-3  # 0.5e-7 deg of latitude is 5.57 mm
