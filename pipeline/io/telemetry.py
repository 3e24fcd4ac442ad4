"""Load, validate and write telemetry tables (contract and column map: docs/telemetry.md).

A telemetry file (CSV or Parquet) has one row per sample time and NaN/empty
cells where a slower sensor has no sample. Loading splits it into one
:class:`Series` per sensor with its own time stamps, in SI units, with GPS
converted to local NED through the track's origin::

    track = load_track("gates.yaml")
    tel = load_telemetry("race.csv", track, columns="mylogger.yaml")
    tel.imu.time, tel.imu.values        # (n,), (n, 6) [ax ay az p q r]
    tel.gps.values                      # (m, 2) [north east] in metres

The simulator builds the same contract as a DataFrame and writes it with
:func:`write_telemetry`; :func:`telemetry_from_frame` turns such a frame into a
:class:`Telemetry` without a file.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from estimation.constants import GRAVITY
from pipeline.errors import RacepathError
from pipeline.io import unit_checks
from pipeline.io.atomic import atomic_path
from pipeline.io.columns import apply_column_map, describe_rows, numeric_column, parse_column_map
from pipeline.io.stamps import is_long, order_rows, widen_long
from pipeline.io.strict_yaml import read_yaml
from pipeline.io.track import Origin, Track

# --- the contract ---------------------------------------------------------------------------------

#: sensor -> its required columns, in the order of Series.values
SENSORS: dict[str, tuple[str, ...]] = {
    "imu": ("ax", "ay", "az", "p", "q", "r"),
    "ahrs": ("roll", "pitch", "yaw"),
    "baro": ("baro_alt",),
    "tas": ("tas",),
    "gps": ("gps_lat", "gps_lon"),
}
GPS_OPTIONAL = ("gps_alt", "gps_sats", "gps_hdop")
#: sensors a log may lack (docs/telemetry.md, "Missing sensors"): no AHRS, no pitot; no baro (then the
#: altitude is the GNSS height, ``gps_alt``).  The IMU and the GPS position are always needed.
OPTIONAL_SENSORS = ("ahrs", "baro", "tas")
REQUIRED = ("time",) + tuple(c for s, cols in SENSORS.items() if s not in OPTIONAL_SENSORS for c in cols)
COLUMNS = ("time",) + tuple(c for cols in SENSORS.values() for c in cols) + GPS_OPTIONAL  # the contract, in order
UNITS = {
    "time": "s", "ax": "m/s^2", "ay": "m/s^2", "az": "m/s^2", "p": "rad/s", "q": "rad/s", "r": "rad/s",
    "roll": "rad", "pitch": "rad", "yaw": "rad", "baro_alt": "m", "tas": "m/s", "gps_lat": "deg",
    "gps_lon": "deg", "gps_alt": "m", "gps_sats": "1", "gps_hdop": "1",
}  # fmt: skip

# --- plausibility limits (documented in docs/telemetry.md) ----------------------------------------
ANGLE_LIMIT = 2.0 * np.pi + 1e-6  # roll, yaw: wrapped to [-pi, pi] or [0, 2 pi); beyond that it is degrees
PITCH_LIMIT = 0.5 * np.pi + 1e-3  # Euler pitch lies in [-pi/2, pi/2]
RATE_LIMIT = np.radians(2000.0)  # rad/s: full scale of common MEMS gyros; a race airplane rolls at ~7 rad/s
FORCE_NORM_MIN = 0.3 * GRAVITY  # median |f| of a flight is ~1 g and more: below 0.3 g the unit is g, not m/s^2
AZ_MEDIAN_MAX = 0.0  # az = -g n < 0 in every upright sample; a positive median is a load factor or a z-up axis
TAS_LIMIT = 200.0  # m/s: far above any propeller race airplane (~100 m/s): km/h or kt read as m/s
GPS_DISTANCE_LIMIT = 200e3  # m from the track origin: farther is the wrong track, swapped lat/lon or radians
GAP_FACTOR = 3.0  # a gap is a step longer than GAP_FACTOR median steps
# A sensor sampled at its own rate never repeats its exact value in most of its samples (noise, float
# resolution: a quantised baro of 0.1 m steps under 0.5 m of noise repeats in ~10-20 % at 50 Hz); more than
# half of the samples equal to the previous one is a logger repeating the last sample (sample-and-hold).
HOLD_FRACTION = 0.5
# The IMU drives the filters' prediction, its inputs interpolated linearly across a step. Below 10 Hz a
# race airplane rolling at ~7 rad/s turns by more than 0.7 rad between samples, beyond what a step can
# interpolate; above 40 kHz is faster than any MEMS output data rate (32 kHz). A rate outside is a time
# unit mistake: ms read as s gives a 50 Hz IMU at 0.05 Hz, s read as ms 50 kHz.
IMU_RATE_MIN = 10.0  # Hz
IMU_RATE_MAX = 40e3  # Hz


@dataclass(frozen=True)
class Series:
    """One sensor's samples: ``time (n,)`` [s] strictly increasing, ``values (n, m)`` in SI units."""

    time: np.ndarray
    values: np.ndarray
    names: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.time)

    def column(self, name: str) -> np.ndarray:
        """The values of one named column, shape (n,)."""
        return self.values[:, self.names.index(name)]

    @property
    def median_dt(self) -> float:
        """Median step between samples [s] (nan with fewer than two samples)."""
        return float(np.median(np.diff(self.time))) if len(self.time) > 1 else float("nan")

    @property
    def rate(self) -> float:
        """Sample rate [Hz] from the median step."""
        return 1.0 / self.median_dt

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.time[-1] - self.time[0]) if len(self.time) else 0.0

    def between(self, lo: float, hi: float) -> Series:
        """The samples stamped in [lo, hi] [s]."""
        m = (self.time >= lo) & (self.time <= hi)
        return Series(self.time[m], self.values[m], self.names)

    def gaps(self, factor: float = GAP_FACTOR) -> np.ndarray:
        """Gaps as rows ``(start, end)`` [s]: steps longer than ``factor`` median steps (GPS outages, dropouts)."""
        if len(self.time) < 2:
            return np.empty((0, 2))
        dt = np.diff(self.time)
        k = np.flatnonzero(dt > factor * self.median_dt)
        return np.column_stack([self.time[k], self.time[k + 1]])


@dataclass(frozen=True)
class Telemetry:
    """A validated telemetry log in SI units, one :class:`Series` per sensor.

    ``imu``: ``[ax ay az p q r]`` (specific force body FRD [m/s^2], body rates [rad/s]);
    ``ahrs``: ``[roll pitch yaw]`` [rad]; ``baro``: ``[baro_alt]`` [m above the origin's altitude];
    ``tas``: ``[tas]`` [m/s]; ``gps``: ``[north east]`` [m] in local NED of ``origin``;
    ``gps_raw``: the GPS columns as logged on the same stamps (``gps_lat gps_lon`` [deg] and
    whichever of ``gps_alt`` [m], ``gps_sats``, ``gps_hdop`` the file has).
    A sensor the log does not have (AHRS, pitot) is an empty Series; without a baro, ``baro`` holds
    the GNSS height above the origin at the GPS stamps and ``altitude`` says ``"gps_alt"``.
    """

    imu: Series
    ahrs: Series
    baro: Series
    tas: Series
    gps: Series
    gps_raw: Series
    origin: Origin
    source: str
    altitude: str = "baro"  # the source of ``baro``: "baro", or "gps_alt" (the log has no baro)

    def has(self, sensor: str) -> bool:
        """True when the log has samples of ``sensor`` (``baro``: a barometer, not the GNSS height)."""
        if sensor == "baro" and self.altitude != "baro":
            return False
        return len(getattr(self, sensor)) > 0

    @property
    def gps_lla(self) -> np.ndarray:
        """GPS (m, 3): lat [deg], lon [deg], alt [m]; alt is NaN when the log has no ``gps_alt``."""
        alt = self.gps_raw.column("gps_alt") if "gps_alt" in self.gps_raw.names else np.full(len(self.gps), np.nan)
        return np.column_stack([self.gps_raw.column("gps_lat"), self.gps_raw.column("gps_lon"), alt])

    def sensors(self) -> dict[str, Series]:
        return {"imu": self.imu, "ahrs": self.ahrs, "baro": self.baro, "tas": self.tas, "gps": self.gps}

    def between(self, lo: float, hi: float) -> Telemetry:
        """The log cut to the samples stamped in [lo, hi] [s] (every sensor, the raw GPS columns too)."""
        return dataclasses.replace(self, **{k: s.between(lo, hi) for k, s in self.sensors().items()},
                                   gps_raw=self.gps_raw.between(lo, hi))

    @property
    def start(self) -> float:
        return float(min(s.time[0] for s in self.sensors().values() if len(s)))

    @property
    def end(self) -> float:
        return float(max(s.time[-1] for s in self.sensors().values() if len(s)))

    def to_frame(self) -> pd.DataFrame:
        """Back to the file contract: one row per distinct stamp, NaN where a sensor has no sample."""
        parts = [
            pd.DataFrame(s.values, index=s.time, columns=SENSORS[k]) for k, s in self.sensors().items()
            if k != "gps" and self.has(k)
        ]
        parts.append(pd.DataFrame(self.gps_raw.values, index=self.gps_raw.time, columns=self.gps_raw.names))
        frame = pd.concat(parts, axis=1).sort_index()
        frame.index.name = "time"
        frame = frame.reset_index()
        return frame[[c for c in COLUMNS if c in frame.columns]]


# --- validation helpers ---------------------------------------------------------------------------


def _sensor_rows(frame: dict[str, np.ndarray], sensor: str, columns: tuple[str, ...], src: str,
                 orig: np.ndarray) -> np.ndarray:
    """Rows where the sensor has a sample; a row with only some of its columns raises (``orig``: data rows)."""
    present = np.column_stack([~np.isnan(frame[c]) for c in columns])
    full = present.all(axis=1)
    partial = np.flatnonzero(present.any(axis=1) & ~full)
    if len(partial):
        k = partial[0]
        have = [c for c, p in zip(columns, present[k], strict=True) if p]
        miss = [c for c, p in zip(columns, present[k], strict=True) if not p]
        raise RacepathError(
            f"{src}: sensor '{sensor}' incomplete at {describe_rows(orig[partial])}: row {orig[k] + 1} has "
            f"{', '.join(have)} but {', '.join(miss)} empty"
        )
    if not full.any():
        raise RacepathError(
            f"{src}: sensor '{sensor}' has no samples: column(s) {', '.join(columns)} empty on every row"
        )
    if full.sum() < 2:
        raise RacepathError(
            f"{src}: sensor '{sensor}' has 1 sample (row {orig[np.flatnonzero(full)[0]] + 1}): a sensor needs at "
            f"least 2 samples, a log at least the first seconds of a flight"
        )
    return np.flatnonzero(full)


def _check_rate(src: str, time: np.ndarray, imu_rows: np.ndarray) -> None:
    """The IMU's median rate within [IMU_RATE_MIN, IMU_RATE_MAX]: else the time column has the wrong unit."""
    rate = 1.0 / float(np.median(np.diff(time[imu_rows])))
    if not IMU_RATE_MIN <= rate <= IMU_RATE_MAX:
        unit = "milliseconds or microseconds read as seconds" if rate < IMU_RATE_MIN else "seconds read as ms or us"
        raise RacepathError(
            f"{src}: column 'time': the IMU samples at {rate:.3g} Hz (median step {1.0 / rate:.3g} s), outside "
            f"[{IMU_RATE_MIN:g} Hz, {IMU_RATE_MAX:g} Hz] of a flight IMU: looks like {unit} "
            f"(column map: time: {{column: ..., unit: ms | us | s}})"
        )


def _check_range(src, name, values, rows, lo, hi, hint):
    """``rows``: the data rows (0-based, as in the file) of ``values``."""
    bad = np.flatnonzero((values < lo) | (values > hi))
    if len(bad):
        raise RacepathError(
            f"{src}: column '{name}' = {values[bad[0]]:.6g} at {describe_rows(rows[bad])} "
            f"outside [{lo:.4g}, {hi:.4g}]: {hint}"
        )


def _check_plausible(src: str, frame: dict[str, np.ndarray], rows: dict[str, np.ndarray], orig: np.ndarray) -> None:
    """Unit mistakes that are detectable: degrees for radians, g for m/s^2, load factor sign, km/h for m/s."""
    deg_hint = "looks like degrees where radians are expected (column map: unit: deg), or an unwrapped angle"
    imu = rows["imu"]
    _check_rate(src, frame["time"], imu)
    a = rows["ahrs"]
    if len(a):
        for c in ("roll", "yaw"):
            _check_range(src, c, frame[c][a], orig[a], -ANGLE_LIMIT, ANGLE_LIMIT, deg_hint)
        _check_range(src, "pitch", frame["pitch"][a], orig[a], -PITCH_LIMIT, PITCH_LIMIT, deg_hint)
    for c in ("p", "q", "r"):
        _check_range(
            src, c, frame[c][imu], orig[imu], -RATE_LIMIT, RATE_LIMIT,
            "beyond a gyro's full scale of 2000 deg/s: looks like deg/s where rad/s are expected (unit: deg/s)",
        )  # fmt: skip
    median_az = float(np.median(frame["az"][imu]))
    if median_az > AZ_MEDIAN_MAX:
        raise RacepathError(
            f"{src}: column 'az': median {median_az:.3g} is positive, but body-z specific force is about "
            f"-9.8 m/s^2 in upright flight (FRD, z down): a load factor in g needs scale -9.80665 in the "
            f"column map, a z-up axis scale -1"
        )
    force = np.column_stack([frame[c][imu] for c in ("ax", "ay", "az")])
    median_norm = float(np.median(np.linalg.norm(force, axis=1)))
    if median_norm < FORCE_NORM_MIN:
        raise RacepathError(
            f"{src}: columns 'ax ay az': median |specific force| {median_norm:.3g} m/s^2 is far below 1 g = "
            f"{GRAVITY} m/s^2: looks like units of g (column map: unit: g)"
        )
    if len(rows["tas"]):
        _check_range(
            src, "tas", frame["tas"][rows["tas"]], orig[rows["tas"]], 0.0, TAS_LIMIT,
            f"a true airspeed must lie in [0, {TAS_LIMIT:g}] m/s (km/h or kt? column map: unit: km/h | kt)",
        )  # fmt: skip
    g = rows["gps"]
    _check_range(src, "gps_lat", frame["gps_lat"][g], orig[g], -90.0, 90.0,
                 "a latitude in degrees (degE7? unit: degE7)")
    _check_range(src, "gps_lon", frame["gps_lon"][g], orig[g], -180.0, 180.0,
                 "a longitude in degrees (degE7? unit: degE7)")
    for c, lo in (("gps_sats", 0.0), ("gps_hdop", 0.0)):
        if c in frame:
            _check_range(src, c, frame[c][g], orig[g], lo, np.inf, "must not be negative")


def _series(time, frame, rows, columns) -> Series:
    if not len(rows):  # a sensor the log does not have
        return Series(np.empty(0), np.empty((0, len(columns))), tuple(columns))
    return Series(time[rows], np.column_stack([frame[c][rows] for c in columns]), tuple(columns))


def telemetry_from_frame(frame: pd.DataFrame, track: Track | Origin, source: str = "<telemetry>") -> Telemetry:
    """Validate a DataFrame in the telemetry contract (SI units) and split it into sensors.

    ``track`` gives the NED origin (a Track or an Origin). Columns outside the contract are
    ignored; a long table (``time, channel, value``) is widened first. Rows are put in time
    order and merged per stamp (:mod:`pipeline.io.stamps`). Every problem raises one
    RacepathError naming ``source``, the column and the rows.
    """
    origin = track.origin if isinstance(track, Track) else track
    if isinstance(frame, pd.DataFrame) and is_long(frame):
        frame = widen_long(frame, source)
    values, orig = _validated_columns(frame, source)
    rows = _all_sensor_rows(values, source, orig)
    _check_plausible(source, values, rows, orig)
    t = values["time"]
    g = rows["gps"]
    lat, lon = values["gps_lat"][g], values["gps_lon"][g]
    alt = values["gps_alt"][g] if "gps_alt" in values else np.full(len(g), origin.alt)
    ned = origin.to_ned(lat, lon, alt)
    distance = np.hypot(ned[:, 0], ned[:, 1])
    far = np.flatnonzero(distance > GPS_DISTANCE_LIMIT)
    if len(far):
        raise RacepathError(
            f"{source}: GPS {distance[far[0]] / 1e3:.0f} km from the track origin at {describe_rows(orig[g[far]])} "
            f"(limit {GPS_DISTANCE_LIMIT / 1e3:.0f} km): wrong track (give its gates.yaml), swapped lat/lon or radians?"
        )
    _cross_check(source, t, values, rows, ned, alt - origin.alt if "gps_alt" in values else None)
    gps_cols = SENSORS["gps"] + tuple(c for c in GPS_OPTIONAL if c in values)
    baro = _series(t, values, rows["baro"], SENSORS["baro"])
    altitude = "baro"
    if not len(baro):  # no baro: the GNSS height above the origin is the altitude (its own sigma: gps_vertical)
        if "gps_alt" not in values:
            raise RacepathError(
                f"{source}: no altitude: the log has neither 'baro_alt' (baro) nor 'gps_alt' (GNSS height); "
                f"the filters need one of them"
            )
        baro, altitude = Series(t[g], (alt - origin.alt)[:, None], SENSORS["baro"]), "gps_alt"
    return Telemetry(
        imu=_series(t, values, rows["imu"], SENSORS["imu"]),
        ahrs=_series(t, values, rows["ahrs"], SENSORS["ahrs"]),
        baro=baro,
        tas=_series(t, values, rows["tas"], SENSORS["tas"]),
        gps=Series(t[g], ned[:, :2], ("north", "east")),
        gps_raw=_series(t, values, g, gps_cols),
        origin=origin,
        source=source,
        altitude=altitude,
    )


def _cross_check(src, t, values, rows, ned, height) -> None:
    """One sensor against another (pipeline.io.unit_checks): gyro vs AHRS, TAS vs GPS, baro vs GNSS height."""
    imu, a, g = rows["imu"], rows["ahrs"], rows["gps"]
    if len(a):
        unit_checks.check_gyro(src, t[imu], np.column_stack([values[c][imu] for c in ("p", "q", "r")]), t[a],
                               np.column_stack([values[c][a] for c in ("roll", "pitch", "yaw")]))
    b = rows["baro"]
    if len(rows["tas"]):
        unit_checks.check_airspeed(src, t[rows["tas"]], values["tas"][rows["tas"]], t[g], ned[:, :2],
                                   t[b] if len(b) else None, values["baro_alt"][b] if len(b) else None)
    if len(b) and height is not None:
        unit_checks.check_baro(src, t[b], values["baro_alt"][b], t[g], height)


def _validated_columns(frame: pd.DataFrame, source: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Contract columns as float arrays in time order, one row per stamp, and each row's data row (0-based).

    Optional GPS columns and optional sensors whose columns are empty everywhere are dropped (absent);
    an optional sensor with only some of its columns in the table raises.
    """
    if not isinstance(frame, pd.DataFrame):
        raise RacepathError(f"{source}: expected a table, got {type(frame).__name__}")
    missing = [c for c in REQUIRED if c not in frame.columns]
    if missing:
        why = {"gps": "no GPS: the filters start from its positions and hold the horizontal position with it between "
                      "camera fixes; ", "imu": "no IMU: it drives the prediction; "}
        lacking = "".join(why[k] for k in ("imu", "gps") if set(SENSORS[k]) <= set(missing))
        if len(missing) == len(REQUIRED):  # not one: the header is not the first line, or another logger's names
            lacking = ("no column of the contract: a title or comment line above the header (column map csv: "
                       "comment, skip_rows), or another logger's names; ")
        raise RacepathError(
            f"{source}: missing required column{'s' if len(missing) > 1 else ''} {', '.join(repr(c) for c in missing)}"
            f" ({lacking}has: {', '.join(map(str, frame.columns[:20]))}; another logger's names need --columns MAP)"
        )
    for sensor in OPTIONAL_SENSORS:
        have = [c for c in SENSORS[sensor] if c in frame.columns]
        if have and len(have) < len(SENSORS[sensor]):
            lack = [c for c in SENSORS[sensor] if c not in frame.columns]
            raise RacepathError(
                f"{source}: sensor '{sensor}' has column(s) {', '.join(have)} but not {', '.join(lack)}: give all of "
                f"them or none (a log without this sensor leaves all of its columns out)"
            )
    if len(frame) == 0:
        raise RacepathError(f"{source}: no data rows")
    values = {c: numeric_column(frame[c], source, f"'{c}'") for c in COLUMNS if c in frame.columns}
    for c in GPS_OPTIONAL:
        if c in values and np.isnan(values[c]).all():
            del values[c]
    for sensor in OPTIONAL_SENSORS:
        cols = SENSORS[sensor]
        if all(c in values and np.isnan(values[c]).all() for c in cols):
            for c in cols:
                del values[c]
    empty = np.flatnonzero(np.isnan(values["time"]))
    if len(empty):
        raise RacepathError(f"{source}: column 'time' is empty at {describe_rows(empty)}")
    return order_rows(values, source)


def _all_sensor_rows(values: dict[str, np.ndarray], source: str, orig: np.ndarray) -> dict[str, np.ndarray]:
    rows = {}
    for sensor, cols in SENSORS.items():
        if sensor == "gps":
            cols = cols + tuple(c for c in GPS_OPTIONAL if c in values)
        if sensor in OPTIONAL_SENSORS and cols[0] not in values:
            rows[sensor] = np.zeros(0, dtype=int)
            continue
        rows[sensor] = _unheld(values, _sensor_rows(values, sensor, cols, source, orig), SENSORS[sensor])
    return rows


def _unheld(values: dict[str, np.ndarray], rows: np.ndarray, columns: tuple[str, ...]) -> np.ndarray:
    """A sensor's rows without the repeats of a sample-and-hold logger (module constant HOLD_FRACTION).

    A logger that writes every sensor on every row repeats a slower sensor's last sample until the next one
    arrives; the filters would take each repeat for a new, independent measurement (a 5 Hz GPS held at
    50 Hz counted ten times, each up to 0.2 s stale).  Where more than HOLD_FRACTION of a sensor's samples
    equal the previous one exactly (all its columns; GPS: lat and lon), only the first of each run is kept.
    """
    if len(rows) < 3:
        return rows
    block = np.column_stack([values[c][rows] for c in columns])
    same = np.r_[False, np.all(block[1:] == block[:-1], axis=1)]
    if same.mean() <= HOLD_FRACTION or np.count_nonzero(~same) < 2:  # no hold pattern, or a constant signal
        return rows
    return rows[~same]


# --- files ----------------------------------------------------------------------------------------


def read_table(path: str | Path, csv_options: dict | None = None) -> pd.DataFrame:
    """Read a CSV or Parquet file as it is (no units, no validation); unreadable files raise RacepathError."""
    path = Path(path)
    if not path.is_file():
        raise RacepathError(f"{path}: no such file")
    try:
        if path.suffix.lower() == ".parquet":
            return pd.read_parquet(path)
        if path.name.lower().endswith((".csv", ".txt", ".csv.gz")):
            # pandas >= 3 parses floats exactly; "a, b" (a space after each comma, as hand-edited files and some
            # loggers write) names the columns "a" and "b", not " b"
            return pd.read_csv(path, **{"skipinitialspace": True, **(csv_options or {})})
    except (OSError, ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise RacepathError(f"{path}: cannot read as {path.suffix[1:]}: {first}") from None
    raise RacepathError(f"{path}: unsupported table format '{path.suffix}' (use .csv or .parquet)")


def load_telemetry(path: str | Path, track: Track | Origin, columns: str | Path | dict | None = None) -> Telemetry:
    """Load a telemetry CSV/Parquet file, validate it and split it into sensors in SI units.

    ``columns``: a column map (path of a YAML file or its parsed dict, docs/telemetry.md) for
    another logger's column names and units; without it the file must follow the contract.
    """
    path = Path(path)
    column_map = None
    if columns is not None:
        map_src = str(columns) if not isinstance(columns, dict) else "<column map>"
        column_map = parse_column_map(columns if isinstance(columns, dict) else read_yaml(columns), map_src)
    raw = read_table(path, column_map.csv_options if column_map else None)
    if is_long(raw):  # the logger's channel names become columns; a column map applies to them
        raw = widen_long(raw, str(path))
    frame = apply_column_map(raw, column_map, str(path)) if column_map else raw
    return telemetry_from_frame(frame, track, str(path))


def contract_frame(data: Telemetry | pd.DataFrame, source: str = "<telemetry>") -> pd.DataFrame:
    """The contract columns of a Telemetry or DataFrame, validated, in contract order, as float64."""
    if isinstance(data, Telemetry):
        return data.to_frame()
    extra = [c for c in data.columns if c not in COLUMNS]
    if extra:
        raise RacepathError(f"{source}: column(s) {', '.join(map(repr, extra))} are not in the telemetry contract")
    if is_long(data):
        data = widen_long(data, source)
    values, orig = _validated_columns(data, source)
    _check_plausible(source, values, _all_sensor_rows(values, source, orig), orig)
    return pd.DataFrame({c: values[c] for c in COLUMNS if c in values})


def write_telemetry(data: Telemetry | pd.DataFrame, path: str | Path) -> None:
    """Write telemetry in the contract as CSV or Parquet (by suffix), atomically.

    A DataFrame is validated first (contract columns only, time strictly increasing, complete
    sensor rows) so that no invalid file is written. CSV keeps every float exactly (shortest
    round-trip repr) and leaves empty cells where a sensor has no sample.
    """
    path = Path(path)
    if path.suffix.lower() not in (".csv", ".parquet"):
        raise RacepathError(f"{path}: unsupported telemetry format '{path.suffix}' (use .csv or .parquet)")
    frame = contract_frame(data, str(path))
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".parquet":
            frame.to_parquet(tmp, index=False)
        else:
            frame.to_csv(tmp, index=False)
