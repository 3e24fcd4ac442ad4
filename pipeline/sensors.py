"""Sensor specifications: the noise levels the filters assume (Q1 and R), like an instrument datasheet.

The paper sets "the diagonals of Q1 and R from information provided by
instrumentation".  These defaults are nominal datasheet-class figures for the
sensors of a race airplane's data logger, not values fitted to any recording:

=====================  ===========  =====================================================
key                    default      meaning and source
=====================  ===========  =====================================================
``accel_noise``        0.10 m/s^2   accelerometer noise per 50 Hz sample, per axis: a MEMS
                                    unit's white noise plus engine/propeller vibration
``gyro_noise``         0.003 rad/s  gyro noise per 50 Hz sample, per axis (~0.17 deg/s)
``ahrs_roll_pitch``    1.0 deg      AHRS dynamic accuracy of roll and pitch (1 sigma)
``ahrs_yaw``           2.0 deg      AHRS dynamic accuracy of heading (1 sigma)
``baro``               1.5 m        barometric altitude noise incl. slow drift (1 sigma)
``tas``                1.0 m/s      pitot true airspeed noise (1 sigma)
``tas_wind``           3.5 m/s      unmodelled along-track wind, added to the TAS R (eq. 9
                                    has no wind): rms of a 5 m/s wind over random headings
``gps``                2.5 m        GPS horizontal noise per axis, open sky (1 sigma)
=====================  ===========  =====================================================

A YAML file with any subset of these keys (angles in degrees) overrides them:
``racepath run --sensors specs.yaml``.  Camera fixes carry their own covariance
from the vision stage.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from pipeline.errors import RacepathError


@dataclass(frozen=True)
class SensorSpecs:
    accel_noise: float = 0.10  # m/s^2 per sample
    gyro_noise: float = 0.003  # rad/s per sample
    ahrs_roll_pitch: float = 1.0  # deg
    ahrs_yaw: float = 2.0  # deg
    baro: float = 1.5  # m
    tas: float = 1.0  # m/s
    tas_wind: float = 3.5  # m/s
    gps: float = 2.5  # m

    def Q1(self) -> np.ndarray:
        """Input noise covariance per IMU sample (paper's Q1): diag(accel^2 I3, gyro^2 I3)."""
        return np.diag(np.r_[np.full(3, self.accel_noise**2), np.full(3, self.gyro_noise**2)])

    def ahrs_cov(self) -> np.ndarray:
        """Covariance (3, 3) of the AHRS [roll pitch yaw] in rad^2."""
        s = np.radians([self.ahrs_roll_pitch, self.ahrs_roll_pitch, self.ahrs_yaw])
        return np.diag(s**2)


def load_specs(path: str | Path | None) -> SensorSpecs:
    """The defaults, overridden by the keys of a YAML file; unknown keys and bad values are errors."""
    if path is None:
        return SensorSpecs()
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise RacepathError(f"{path}: cannot read: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise RacepathError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise RacepathError(f"{path}: expected a mapping of sensor noise levels")
    fields = {f.name for f in dataclasses.fields(SensorSpecs)}
    values = {}
    for key, value in data.items():
        if key not in fields:
            raise RacepathError(f"{path}: unknown key '{key}' (allowed: {', '.join(sorted(fields))})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
            raise RacepathError(f"{path}: key '{key}' must be a non-negative number, got {value!r}")
        values[key] = float(value)
    return SensorSpecs(**values)
