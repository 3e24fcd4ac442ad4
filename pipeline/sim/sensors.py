"""Sensor models of the simulated race: IMU, AHRS, barometer, pitot, GPS.

Each function takes the true signal at its sensor's stamps, the sensor's config
section and its own random generator, and returns the measurement plus the true
error components (so the truth tables can carry them and tests can check them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from pipeline.sim.scenario import AhrsConfig, BaroConfig, GpsConfig, ImuConfig, TasConfig


def _random_walk(rng, n: int, dt: float, density: float, dim: int) -> np.ndarray:
    """Random walk starting at 0: increments N(0, density^2 dt)."""
    steps = rng.normal(0.0, density * np.sqrt(dt), (n, dim))
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)


def imu(t: np.ndarray, specific_force: np.ndarray, omega: np.ndarray, cfg: ImuConfig, rng):
    """Accelerometer and gyro: true + (constant + random-walk bias) + white noise, saturated.

    With ``accel_scale_error`` s > 0 the accelerometer measures (I + E) f: E (3, 3) is drawn once per
    race, every entry N(0, s^2) (diagonal: scale factors, off-diagonal: cross-axis sensitivity),
    after the other draws, so a scenario without it draws the same numbers as before.

    Returns (measured (n, 6) [ax ay az p q r], bias (n, 6) true biases).
    """
    n = len(t)
    dt = 1.0 / cfg.rate
    bias = np.empty((n, 6))
    bias[:, :3] = np.asarray(cfg.accel_bias) + _random_walk(rng, n, dt, cfg.accel_bias_walk, 3)
    bias[:, 3:] = np.asarray(cfg.gyro_bias) + _random_walk(rng, n, dt, cfg.gyro_bias_walk, 3)
    noise = np.concatenate(
        [rng.normal(0.0, cfg.accel_noise, (n, 3)), rng.normal(0.0, cfg.gyro_noise, (n, 3))], axis=1
    )
    if cfg.accel_scale_error > 0.0:
        scale = np.eye(3) + rng.normal(0.0, cfg.accel_scale_error, (3, 3))
        specific_force = specific_force @ scale.T
    measured = np.concatenate([specific_force, omega], axis=1) + bias + noise
    measured[:, :3] = np.clip(measured[:, :3], -cfg.accel_range, cfg.accel_range)
    measured[:, 3:] = np.clip(measured[:, 3:], -cfg.gyro_range, cfg.gyro_range)
    return measured, bias


def ahrs(t: np.ndarray, euler: np.ndarray, load: np.ndarray, cfg: AhrsConfig, rng):
    """Euler angles with white noise plus a slowly varying error in sustained high-g turns.

    The slow error follows a first-order lag (time constant ``time_constant``)
    towards ``turn_error`` scaled by how far the load factor exceeds
    ``turn_threshold`` (full at ``turn_full``), and relaxes back to zero after
    the turn, as an AHRS whose gravity reference is fooled by the turn.
    Returns (measured (n, 3) wrapped to (-pi, pi], slow error (n, 3) [rad]).
    """
    scale = np.clip((load - cfg.turn_threshold) / (cfg.turn_full - cfg.turn_threshold), 0.0, 1.0)
    target = scale[:, None] * np.radians(cfg.turn_error)
    decay = np.exp(-1.0 / (cfg.rate * cfg.time_constant))  # exact discretisation of the lag
    slow = lfilter([1.0 - decay], [1.0, -decay], target, axis=0)
    measured = euler + slow + rng.normal(0.0, np.radians(cfg.noise), (len(t), 3))
    measured = np.angle(np.exp(1j * measured))
    return measured, slow


def baro(t: np.ndarray, altitude: np.ndarray, cfg: BaroConfig, rng):
    """Barometric altitude: true + offset + linear drift + white noise.  Returns (measured, drift)."""
    drift = cfg.offset + cfg.drift * t
    return altitude + drift + rng.normal(0.0, cfg.noise, len(t)), drift


def tas(true_tas: np.ndarray, cfg: TasConfig, rng) -> np.ndarray:
    """Pitot true airspeed: true + bias + white noise."""
    return true_tas + cfg.bias + rng.normal(0.0, cfg.noise, len(true_tas))


@dataclass(frozen=True)
class GpsErrors:
    measured: np.ndarray  # (n, 3) NED measured position, NaN rows for dropouts
    bias: np.ndarray  # (n, 3) slowly varying bias (zero outside the unreliable windows)
    unreliable: np.ndarray  # (n,) bool, inside a window
    outlier: np.ndarray  # (n,) bool, gross outlier
    dropout: np.ndarray  # (n,) bool


def gps(t: np.ndarray, position: np.ndarray, windows: list[tuple[float, float]], cfg: GpsConfig, rng) -> GpsErrors:
    """GPS fixes: white noise; inside unreliable windows a slowly varying 50-200 m bias,
    extra noise, dropouts and gross outliers."""
    n = len(t)
    u = cfg.unreliable
    inside = np.zeros(n, bool)
    bias = np.zeros((n, 3))
    for start, end in windows:
        sel = (t >= start) & (t <= end)
        inside |= sel
        tau = t[sel] - start
        mid, half = 0.5 * (u.bias_min + u.bias_max), 0.5 * (u.bias_max - u.bias_min)
        magnitude = mid + half * np.sin(2.0 * np.pi * tau / u.bias_period + rng.uniform(0.0, 2.0 * np.pi))
        heading = rng.uniform(0.0, 2.0 * np.pi) + np.radians(rng.uniform(-u.bias_turn_rate, u.bias_turn_rate)) * tau
        up = rng.choice([-1.0, 1.0])
        bias[sel] = np.column_stack(
            [magnitude * np.cos(heading), magnitude * np.sin(heading), up * u.vertical_bias * magnitude]
        )
    std_h = np.where(inside, np.hypot(cfg.noise, u.noise), cfg.noise)
    std_v = np.where(inside, np.hypot(cfg.alt_noise, u.noise), cfg.alt_noise)
    noise = rng.normal(0.0, 1.0, (n, 3)) * np.column_stack([std_h, std_h, std_v])
    outlier = inside & (rng.uniform(size=n) < u.outlier)
    size = rng.uniform(u.outlier_min, u.outlier_max, n)
    direction = rng.uniform(0.0, 2.0 * np.pi, n)
    jump = np.column_stack([size * np.cos(direction), size * np.sin(direction), np.zeros(n)]) * outlier[:, None]
    dropout = rng.uniform(size=n) < np.where(inside, u.dropout, cfg.dropout)
    measured = position + bias + noise + jump
    measured[dropout] = np.nan
    return GpsErrors(measured, bias, inside, outlier & ~dropout, dropout)
