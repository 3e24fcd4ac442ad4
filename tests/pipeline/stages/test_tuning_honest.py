"""The filters' 0.99 position ellipses contain the truth on a simulated race they were not tuned on.

A 2-lap race with seed 11 (the tuning looked at seeds 1-2 of 2-lap races), the specs' noise model
(pipeline.io.sensor_specs), camera fixes from the true passages with the vision's typical covariance.
Coverage is a mean of correlated indicators: with a decorrelation time tau the window of length T
holds ~T / tau independent looks, and the bound is the 1 % quantile of Binomial(T / tau, 0.99)
(the test fails 1 % of the time for an honest filter, and nearly always for the paper's x100 IMM
model 2 against 50-200 m jamming offsets, whose coverage there was 0.25-0.45).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binom

from pipeline.io.sensor_specs import SensorSpecs
from pipeline.io.telemetry import telemetry_from_frame
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import simulate_race
from pipeline.stages import estimate
from pipeline.stages.evaluate import in_windows
from pipeline.stages.job import truth_from_race
from pipeline.stages.results import VARIANT_BY_KEY

GPS_JAMMED = 250.0  # m: the stated jamming budget beyond the paper's x100 (docs/estimation.md)
TAU_GOOD = 2.0  # s, error decorrelation with 5 Hz GPS (a few GPS epochs + the AHRS/TAS time constants)
TAU_JAM = 5.0  # s, dead-reckoning error decorrelation in a jammed window (the camera fixes are ~2-4 s apart)


def _coverage_bound(duration: float, tau: float) -> float:
    n = max(int(duration / tau), 1)
    return float(binom.ppf(0.01, n, 0.99)) / n


@pytest.fixture(scope="module")
def race_run():
    track = load_track(default_track_path())
    race = simulate_race(track, seed=11, laps=2)
    tel = telemetry_from_frame(race.telemetry, track, "seed 11")
    rng = np.random.default_rng(11)
    t = race.passages["time"].to_numpy(float)
    ne = np.column_stack([np.interp(t, race.truth["time"], race.truth[c]) for c in ("x_E", "y_E")])
    n = np.array([np.asarray(track.normal(g), float)[:2] for g in race.passages["gate_id"].astype(str)])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    r = np.column_stack([-n[:, 1], n[:, 0]])
    cov = 0.3**2 * np.einsum("ki,kj->kij", n, n) + 1.0**2 * np.einsum("ki,kj->kij", r, r)
    fix = ne + np.einsum("kij,kj->ki", np.linalg.cholesky(cov), rng.normal(size=ne.shape))
    fixes = pd.DataFrame({"time": t, "north": fix[:, 0], "east": fix[:, 1], "cov_nn": cov[:, 0, 0],
                          "cov_ne": cov[:, 0, 1], "cov_ee": cov[:, 1, 1]})
    problem = estimate.build_problem(tel, fixes, SensorSpecs(gps_jammed=GPS_JAMMED))
    est = estimate.run_variants(problem, [VARIANT_BY_KEY["filter3_g"], VARIANT_BY_KEY["smoother3_g"]])
    return est, truth_from_race(race)


def _coverage(est, truth, jammed: bool):
    sel = (truth.time >= est.time[0]) & (truth.time <= est.time[-1])
    tt, tn = truth.time[sel], truth.ned[sel]
    tt, tn = tt[in_windows(tt, truth.windows) == jammed], tn[in_windows(tt, truth.windows) == jammed]
    d = est.position_at(tt)[:, :2] - tn[:, :2]
    P = est.P_pos_at(tt)[:, :2, :2]
    nees = np.einsum("ki,kij,kj->k", d, np.linalg.inv(P), d)
    return float(np.mean(nees <= -2.0 * np.log(0.01))), float(tt[-1] - tt[0]) if len(tt) else 0.0  # chi2(2) 0.99


def test_smoother3_g_ellipse_coverage_while_gps_good_is_binomially_consistent_with_099(race_run):
    est, truth = race_run
    cover, duration = _coverage(est["smoother3_g"], truth, jammed=False)
    assert cover >= _coverage_bound(duration, TAU_GOOD)


def test_filter3_g_ellipse_coverage_in_jammed_windows_is_binomially_consistent_with_099(race_run):
    est, truth = race_run
    cover, _ = _coverage(est["filter3_g"], truth, jammed=True)
    jam = sum(b - a for a, b in truth.windows if a < est["filter3_g"].time[-1])
    assert cover >= _coverage_bound(jam, TAU_JAM)
