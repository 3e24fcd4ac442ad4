"""A simulated race with one GPS gap, and the IMU errors the filters budget for but the simulator lacks.

The simulator's IMU has no scale-factor or cross-axis error (pipeline/sim/sensors.py); the robust
profile budgets for them at the specs (``accel_scale_error``, ``gyro_scale_error``:
pipeline/io/sensor_specs.py).  :func:`with_scale_errors` draws them per seed at the specs' default
class, a matrix I + S (every entry of S normal, sigma SCALE_ERROR) applied to the logged accelerometer
and gyro triads, so that the real error of a dead-reckoned gap contains what the filter's sigma budgets
for (bench/bench_gps_gap.py, tests/pipeline/stages/test_gap_consistency.py).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.sim.race import simulate_race
from pipeline.sim.scenario import parse_scenario

SCALE_ERROR = 0.005  # per entry of S, accelerometer and gyro: the specs' default class (the truth, not the filter's)


def with_scale_errors(frame: pd.DataFrame, seed: int) -> pd.DataFrame:
    """The log's IMU triads times I + S, S drawn at SCALE_ERROR (module doc)."""
    rng = np.random.default_rng(9000 + seed)
    out = frame.copy()
    for cols in (["ax", "ay", "az"], ["p", "q", "r"]):
        M = np.eye(3) + rng.normal(0.0, SCALE_ERROR, (3, 3))
        out[cols] = frame[cols].to_numpy(float) @ M.T
    return out


def gap_race(track, seed: int, gap: float, laps: int, start: float | None = None):
    """(race, gap start): a race without jammed windows and one GPS dropout of ``gap`` s from ``start``
    (None: a random time in 12-20 s)."""
    if start is None:
        start = float(np.random.default_rng(7000 + seed).uniform(12.0, 20.0))
    sc = parse_scenario({"gps": {"windows": [], "faults": [{"kind": "dropout", "start": start,
                                                            "end": start + gap}]}}, "<gap flight>")
    return simulate_race(track, sc, seed=seed, laps=laps), start


def gap_errors(est, race, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(|e| (k,), sigma = sqrt(trace P_NE) (k,), NEES e' P^-1 e (k,)) of an Estimate's horizontal position."""
    tr = race.truth
    t = np.asarray(times, float)
    true = np.column_stack([np.interp(t, tr["time"], tr[c]) for c in ("x_E", "y_E")])
    d = est.position_at(t)[:, :2] - true
    P = est.P_pos_at(t)[:, :2, :2]
    nees = np.einsum("ki,kij,kj->k", d, np.linalg.inv(P), d)
    return np.linalg.norm(d, axis=1), np.sqrt(np.trace(P, axis1=1, axis2=2)), nees
