"""A scenario whose sensors err as the filters assume: every noise level drawn from the SensorSpecs.

A filter-credibility Monte Carlo (Bar-Shalom's NEES test) needs truths drawn from the model the
filter assumes; the built-in scenario's sensors are quieter than the datasheet budget the filters
read (pipeline.io.sensor_specs), so NEES and NIS of a Monte Carlo on it measure the mismatch, not
the filter.  ``scenario_from_specs`` is the one map SensorSpecs -> the scenario's sensor sections
(no number of its own): white noise from the specs' sigmas and densities, the per-flight constants
(biases, AHRS turn error, baro offset and drift, steady wind, scale errors) drawn once per race
from the specs' 1 sigma, as the filters' priors have them.  The base scenario keeps the rest:
trajectory, rates, GPS time offset, unreliable windows and faults (what a study varies), and the
vertical gusts (no spec: the filters carry no vertical wind).

IMU: per-sample sigma = density sqrt(rate) (Q1 = density^2 rate), turn-on biases N(0, turn_on^2)
per axis, no bias walk (the specs give turn-on biases only), scale and cross-axis errors
N(0, ``accel_scale_error``^2) per matrix entry (the error behind the robust profile's velocity walk).
AHRS: white roll/pitch/yaw sigmas; the high-g turn error a draw N(0, ``ahrs_turn_error``^2) per axis,
built up from ``ahrs_turn_onset`` to ``ahrs_turn_full`` g with ``ahrs_time_constant``.
Baro: white ``baro``, offset N(0, ``baro_offset``^2), drift N(0, ``baro_drift``^2).  Pitot: ``tas``.
GPS: ``gps`` per horizontal axis, ``gps_vertical``.  Wind: steady N(0, ``wind_speed``^2) per
horizontal axis (the wind states' prior), gusts of ``wind_gust`` per axis whose sum-of-sines periods
span the 10-90 % variance band of the first-order Gauss-Markov gust the filter assumes, tau =
``wind_gust_length`` / design speed: its variance below frequency f is (2/pi) arctan(2 pi f tau),
so the band is periods 2 pi tau / tan(0.45 pi) .. 2 pi tau / tan(0.05 pi) (~ tau .. 40 tau).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.errors import RacepathError
from pipeline.io.sensor_specs import SensorSpecs
from pipeline.sim.scenario import Scenario

GUST_BAND = (0.10, 0.90)  # fractions of the Gauss-Markov gust variance between the shortest and longest period


def gust_periods(tau: float) -> tuple[float, float]:
    """(shortest, longest) period [s] holding the GUST_BAND of a Gauss-Markov process's variance (module doc)."""
    lo, hi = GUST_BAND
    return 2.0 * np.pi * tau / np.tan(hi * np.pi / 2.0), 2.0 * np.pi * tau / np.tan(lo * np.pi / 2.0)


def scenario_from_specs(specs: SensorSpecs, base: Scenario, rng: np.random.Generator) -> Scenario:
    """``base`` with its sensor and wind errors from ``specs``; per-race constants drawn from ``rng``."""
    if specs.wind_gust_length <= 0.0 and specs.wind_gust > 0.0:
        raise RacepathError("sensor specs: wind_gust_length must be > 0 to simulate the gusts the filters assume "
                            "(Monte Carlo sim_noise: specs)")
    if specs.ahrs_turn_full <= specs.ahrs_turn_onset:
        raise RacepathError("sensor specs: ahrs_turn_full must be above ahrs_turn_onset to simulate the AHRS turn "
                            "error (Monte Carlo sim_noise: specs)")
    imu = base.imu
    rate = imu.rate
    imu = dataclasses.replace(
        imu, accel_noise=specs.accel_noise_density * np.sqrt(rate),
        gyro_noise=specs.gyro_noise_density * np.sqrt(rate),
        accel_bias=tuple(map(float, rng.normal(0.0, specs.accel_bias_turn_on, 3))),
        gyro_bias=tuple(map(float, rng.normal(0.0, specs.gyro_bias_turn_on, 3))),
        accel_bias_walk=0.0, gyro_bias_walk=0.0, accel_scale_error=specs.accel_scale_error)
    ahrs = dataclasses.replace(
        base.ahrs, noise=(specs.ahrs_roll_pitch, specs.ahrs_roll_pitch, specs.ahrs_yaw),
        turn_error=tuple(map(float, rng.normal(0.0, specs.ahrs_turn_error, 3))), turn_threshold=specs.ahrs_turn_onset,
        turn_full=specs.ahrs_turn_full, time_constant=specs.ahrs_time_constant)
    baro = dataclasses.replace(base.baro, noise=specs.baro, offset=float(rng.normal(0.0, specs.baro_offset)),
                               drift=float(rng.normal(0.0, specs.baro_drift)))
    tas = dataclasses.replace(base.tas, noise=specs.tas, bias=0.0)
    gps = dataclasses.replace(base.gps, noise=specs.gps, alt_noise=specs.gps_vertical)
    shortest, longest = (gust_periods(specs.wind_gust_length / base.trajectory.speed) if specs.wind_gust > 0.0
                         else (base.wind.gust_period_min, base.wind.gust_period_max))  # no gusts: periods unused
    north, east = rng.normal(0.0, specs.wind_speed, 2)
    wind = dataclasses.replace(base.wind, steady=(float(north), float(east), base.wind.steady[2]),
                               gust_std=specs.wind_gust, gust_period_min=shortest, gust_period_max=longest)
    return dataclasses.replace(base, name=f"{base.name} (sensors from the specs)", imu=imu, ahrs=ahrs, baro=baro,
                               tas=tas, gps=gps, wind=wind)
