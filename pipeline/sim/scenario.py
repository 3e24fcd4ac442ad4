"""Scenario of a simulated race: trajectory shape, wind, sensor errors, unreliable GPS.

A scenario YAML overrides any subset of the built-in ``paper-like`` defaults
(schema and units: docs/scenario.md).  Validation is strict: an unknown key, a
value of the wrong type or out of range raises one RacepathError naming the file
and the dotted key (``gps.unreliable.noise``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimation.constants import GRAVITY as G0
from pipeline.errors import RacepathError
from pipeline.io.strict_yaml import read_yaml


def _num(default, lo=-np.inf, hi=np.inf, doc=""):
    return field(default=default, metadata={"lo": lo, "hi": hi, "doc": doc})


def _vec(default, lo=-np.inf, hi=np.inf, doc=""):
    return field(default_factory=lambda: tuple(default), metadata={"lo": lo, "hi": hi, "doc": doc, "len": len(default)})


@dataclass(frozen=True)
class TrajectoryConfig:
    gate_altitude: float = _num(20.0, 15.0, 25.0, "m above ground at the gate centres (mean)")
    gate_altitude_spread: float = _num(2.0, 0.0, 5.0, "m, uniform +- spread of the gate altitude, per gate")
    gate_offset: float = _num(2.5, 0.0, 5.0, "m, uniform +- spread of the crossing point along the gate line")
    speed: float = _num(90.0, 70.0, 100.0, "m/s design speed on the straights")
    turn_speed: float = _num(80.0, 70.0, 100.0, "m/s design speed in the high-g turn")
    turn_load: float = _num(9.0, 2.0, 10.0, "g peak load factor of a level high-g turn (design)")
    climb_angle: float = _num(35.0, 20.0, 80.0, "deg climb/dive angle of the vertical turning maneuver")
    pull_load: float = _num(6.0, 2.0, 10.0, "g peak acceleration of the pull-up / pull-out (design)")
    climb_energy: float = _num(0.8, 0.0, 1.0, "fraction of the climb height paid in kinetic energy")
    lead_in: float = _num(4.0, 1.0, 20.0, "s of straight flight before the first gate")
    lead_out: float = _num(3.0, 1.0, 20.0, "s of straight flight after the last gate")
    alpha_1g: float = _num(2.0, -5.0, 10.0, "deg angle of attack at 1 g and the design speed")
    alpha_per_g: float = _num(1.0, 0.0, 3.0, "deg of angle of attack per g of lift (at the design speed)")
    sideslip: float = _num(0.8, 0.0, 5.0, "deg amplitude of the slowly varying sideslip")
    rate: float = _num(500.0, 500.0, 5000.0, "Hz of the generated high-rate truth")


@dataclass(frozen=True)
class WindConfig:
    steady: tuple = _vec((3.0, -4.0, 0.0), -30.0, 30.0, "m/s steady wind, NED velocity of the air")
    gust_std: float = _num(1.5, 0.0, 10.0, "m/s standard deviation of the gusts, per axis (horizontal)")
    gust_vertical_std: float = _num(0.5, 0.0, 5.0, "m/s standard deviation of the vertical gusts")
    gust_period_min: float = _num(2.0, 0.5, 60.0, "s shortest gust period")
    gust_period_max: float = _num(15.0, 0.5, 300.0, "s longest gust period")


@dataclass(frozen=True)
class ImuConfig:
    rate: float = _num(50.0, 10.0, 1000.0, "Hz")
    accel_noise: float = _num(0.1, 0.0, 10.0, "m/s^2 white noise std per sample and axis")
    gyro_noise: float = _num(0.003, 0.0, 1.0, "rad/s white noise std per sample and axis")
    accel_bias: tuple = _vec((0.15, -0.10, 0.20), -5.0, 5.0, "m/s^2 constant bias (x y z)")
    gyro_bias: tuple = _vec((0.004, -0.003, 0.002), -0.5, 0.5, "rad/s constant bias (p q r)")
    accel_bias_walk: float = _num(0.002, 0.0, 1.0, "m/s^2/sqrt(s) bias random-walk density")
    gyro_bias_walk: float = _num(2e-5, 0.0, 0.1, "rad/s/sqrt(s) bias random-walk density")
    accel_scale_error: float = _num(0.0, 0.0, 0.1, "std of each entry of the accelerometer's scale and cross-axis "
                                    "error matrix (fraction of the load; one draw per race)")
    accel_range: float = _num(16.0 * G0, 1.0, 1000.0, "m/s^2 saturation (+-)")
    gyro_range: float = _num(float(np.radians(2000.0)), 0.1, 100.0, "rad/s saturation (+-)")


@dataclass(frozen=True)
class AhrsConfig:
    rate: float = _num(50.0, 1.0, 1000.0, "Hz")
    noise: tuple = _vec((0.3, 0.3, 0.8), 0.0, 20.0, "deg white noise std of roll pitch yaw")
    turn_error: tuple = _vec((3.0, 2.0, 4.0), -30.0, 30.0, "deg error the AHRS settles to in a sustained high-g turn")
    turn_threshold: float = _num(3.0, 1.0, 20.0, "g of load factor above which the AHRS error builds up")
    turn_full: float = _num(7.0, 1.0, 30.0, "g of load factor at which the error target is full")
    time_constant: float = _num(2.0, 0.1, 60.0, "s time constant of the AHRS error build-up and recovery")


@dataclass(frozen=True)
class BaroConfig:
    rate: float = _num(50.0, 1.0, 1000.0, "Hz")
    noise: float = _num(0.5, 0.0, 20.0, "m white noise std")
    offset: float = _num(1.5, -100.0, 100.0, "m constant offset")
    drift: float = _num(0.02, -1.0, 1.0, "m/s linear drift")


@dataclass(frozen=True)
class TasConfig:
    rate: float = _num(50.0, 1.0, 1000.0, "Hz")
    noise: float = _num(0.8, 0.0, 20.0, "m/s white noise std")
    bias: float = _num(0.0, -20.0, 20.0, "m/s constant bias")


@dataclass(frozen=True)
class UnreliableConfig:
    bias_min: float = _num(50.0, 0.0, 5000.0, "m smallest magnitude of the slowly varying horizontal bias")
    bias_max: float = _num(200.0, 0.0, 5000.0, "m largest magnitude of the slowly varying horizontal bias")
    bias_period: float = _num(12.0, 1.0, 600.0, "s period of the bias magnitude variation")
    bias_turn_rate: float = _num(4.0, 0.0, 90.0, "deg/s largest rotation rate of the bias direction")
    vertical_bias: float = _num(0.3, 0.0, 5.0, "ratio of the altitude bias to the horizontal bias magnitude")
    noise: float = _num(10.0, 0.0, 1000.0, "m extra white noise std per axis")
    dropout: float = _num(0.15, 0.0, 1.0, "probability that a fix is missing")
    outlier: float = _num(0.05, 0.0, 1.0, "probability that a fix is a gross outlier")
    outlier_min: float = _num(300.0, 0.0, 1e5, "m smallest gross-outlier offset")
    outlier_max: float = _num(1000.0, 0.0, 1e5, "m largest gross-outlier offset")


@dataclass(frozen=True)
class Window:
    """An unreliable-GPS window, by time [s] or by gate passages."""

    start: float | None = None
    end: float | None = None
    from_gate: str | None = None
    to_gate: str | None = None
    lap: int | None = None
    builtin: bool = False  # a window of the built-in scenario: left out on a track without its gates


@dataclass(frozen=True)
class GpsConfig:
    rate: float = _num(5.0, 0.1, 100.0, "Hz")
    time_offset: float = _num(0.007, 0.0, 10.0, "s offset of the GPS stamps from the IMU stamps")
    noise: float = _num(2.0, 0.0, 100.0, "m white noise std, north and east")
    alt_noise: float = _num(4.0, 0.0, 100.0, "m white noise std of the GPS altitude")
    dropout: float = _num(0.0, 0.0, 1.0, "probability of a missing fix outside the unreliable windows")
    unreliable: UnreliableConfig = field(default_factory=UnreliableConfig)
    windows: tuple = field(
        default_factory=lambda: (
            # by position in the track's order, so the default fits any track of 8 gates or more ("#5": its
            # 5th gate); on a shorter track (a single gate, a sprint) the built-in windows are left out
            Window(from_gate="#5", to_gate="#8", lap=1, builtin=True),
            Window(from_gate="#5", to_gate="#1", lap=2, builtin=True),
        )
    )
    faults: tuple = ()  # pipeline.sim.faults.Fault, injected on top of the windows


@dataclass(frozen=True)
class Scenario:
    name: str = "paper-like"
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    ahrs: AhrsConfig = field(default_factory=AhrsConfig)
    baro: BaroConfig = field(default_factory=BaroConfig)
    tas: TasConfig = field(default_factory=TasConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)

    def to_dict(self) -> dict:
        """Plain mapping of every parameter (for meta.yaml); windows as written."""
        return _plain(self)


def _plain(obj):
    if dataclasses.is_dataclass(obj):
        out = {}
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if isinstance(obj, Window) and (value is None or f.name == "builtin"):
                continue
            out[f.name] = _plain(value)
        return out
    if isinstance(obj, tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj)
    return obj


def _fail(src, key, msg) -> RacepathError:
    return RacepathError(f"{src}: key '{key}': {msg}")


def _number(src, key, value, lo, hi):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(src, key, f"must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not np.isfinite(value) or not lo <= value <= hi:
        raise _fail(src, key, f"= {value} out of range [{lo}, {hi}]")
    return value


def _build(cls, data, src, prefix):
    """Overlay the mapping ``data`` on the defaults of dataclass ``cls``."""
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise _fail(src, prefix.rstrip("."), f"must be a mapping, got {type(data).__name__}")
    names = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in names:
            raise _fail(src, dotted, f"unknown key (allowed: {', '.join(sorted(names))})")
        f = names[key]
        default = cls().__getattribute__(key)
        if dataclasses.is_dataclass(default):
            values[key] = _build(type(default), value, src, dotted + ".")
        elif key == "windows":
            values[key] = _windows(value, src, dotted)
        elif key == "faults":
            from pipeline.sim.faults import parse_faults

            values[key] = parse_faults(value, src, dotted)
        elif key == "name":
            if not isinstance(value, str):
                raise _fail(src, dotted, f"must be a string, got {type(value).__name__}")
            values[key] = value
        elif isinstance(default, tuple):
            n = f.metadata["len"]
            if not isinstance(value, list) or len(value) != n:
                raise _fail(src, dotted, f"must be a list of {n} numbers, got {value!r}")
            values[key] = tuple(
                _number(src, f"{dotted}[{i}]", v, f.metadata["lo"], f.metadata["hi"]) for i, v in enumerate(value)
            )
        else:
            values[key] = _number(src, dotted, value, f.metadata["lo"], f.metadata["hi"])
    return cls(**values)


def _windows(value, src, key) -> tuple:
    if not isinstance(value, list):
        raise _fail(src, key, f"must be a list of windows, got {type(value).__name__}")
    out = []
    for i, w in enumerate(value):
        where = f"{key}[{i}]"
        if not isinstance(w, dict):
            raise _fail(src, where, f"must be a mapping, got {type(w).__name__}")
        allowed = {"start", "end", "from_gate", "to_gate", "lap"}
        for k in w:
            if k not in allowed:
                raise _fail(src, f"{where}.{k}", f"unknown key (allowed: {', '.join(sorted(allowed))})")
        if "start" in w or "end" in w:
            if set(w) != {"start", "end"}:
                raise _fail(src, where, "a time window needs exactly 'start' and 'end' [s]")
            start = _number(src, f"{where}.start", w["start"], 0.0, 1e6)
            end = _number(src, f"{where}.end", w["end"], 0.0, 1e6)
            if end <= start:
                raise _fail(src, f"{where}.end", f"= {end} must be after start = {start}")
            out.append(Window(start=start, end=end))
        else:
            for k in ("from_gate", "to_gate", "lap"):
                if k not in w:
                    raise _fail(src, f"{where}.{k}", "missing (a gate window needs from_gate, to_gate and lap)")
            lap = w["lap"]
            if isinstance(lap, bool) or not isinstance(lap, int) or lap < 1:
                raise _fail(src, f"{where}.lap", f"must be a positive integer, got {lap!r}")
            out.append(Window(from_gate=str(w["from_gate"]), to_gate=str(w["to_gate"]), lap=lap))
    return tuple(out)


def _check_consistency(s: Scenario, src: str) -> None:
    u = s.gps.unreliable
    if u.bias_max < u.bias_min:
        raise _fail(src, "gps.unreliable.bias_max", f"= {u.bias_max} is below bias_min = {u.bias_min}")
    if u.outlier_max < u.outlier_min:
        raise _fail(src, "gps.unreliable.outlier_max", f"= {u.outlier_max} is below outlier_min = {u.outlier_min}")
    if s.wind.gust_period_max < s.wind.gust_period_min:
        raise _fail(src, "wind.gust_period_max", "is below wind.gust_period_min")
    if s.ahrs.turn_full <= s.ahrs.turn_threshold:
        raise _fail(src, "ahrs.turn_full", "must be above ahrs.turn_threshold")
    rate_ratio = s.trajectory.rate / s.imu.rate
    if abs(rate_ratio - round(rate_ratio)) > 1e-9:
        raise _fail(src, "trajectory.rate", f"must be a whole multiple of imu.rate = {s.imu.rate}")
    for key in ("ahrs", "baro", "tas", "gps"):
        ratio = s.imu.rate / getattr(s, key).rate
        if abs(ratio - round(ratio)) > 1e-9:
            raise _fail(src, f"{key}.rate", f"must divide imu.rate = {s.imu.rate} (a whole number of IMU periods)")


def parse_scenario(data, src: str = "<scenario>") -> Scenario:
    """Validate a parsed scenario mapping (None or {} = the paper-like default)."""
    scenario = _build(Scenario, data if data is not None else {}, src, "")
    _check_consistency(scenario, src)
    return scenario


def load_scenario(path: str | Path | None) -> Scenario:
    """Read a scenario YAML; None or 'paper-like' gives the built-in default."""
    if path is None or str(path) == "paper-like":
        return Scenario()
    path = Path(path)
    data = read_yaml(path)
    return parse_scenario(data, str(path))
