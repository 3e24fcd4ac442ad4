"""Dead reckoning through a GPS gap: the robust profile's predicted position sigma bounds the real error
and does not overstate it by more than OVERSTATE (docs/estimation.md, "Dead-reckoning growth").

A 1-lap race of the default track with 20 s of GPS removed, telemetry only, the IMU given the scale and
cross-axis errors the specs budget for (tests/support/gap_flight.py).  The old Q2 (a random walk on the
body velocities: u, v at a^2 T = 1.44 (m/s)^2/s, w and the quaternion at the paper's) grew the sigma as
t^1.5 to 3-4 x the real error: bench/bench_gps_gap.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from pipeline.io.sensor_specs import SensorSpecs
from pipeline.io.telemetry import telemetry_from_frame
from pipeline.io.track import default_track_path, load_track
from pipeline.stages import estimate
from pipeline.stages.results import VARIANT_BY_KEY
from tests.support.gap_flight import gap_errors, gap_race, with_scale_errors

GAP, START = 20.0, 12.0  # s: a 20 s gap inside the 38 s lap
AT = np.arange(5.0, GAP + 1e-9, 5.0)  # s into the gap
# rms sigma / rms error over the gap's samples, 1 if honest.  The samples of one gap are strongly correlated:
# two seeds give ~4 degrees of freedom (two 2-D errors), so even an honest filter exceeds 2.5 with ~4 %
# probability (chi2_4 < 4 / 2.5^2).  2.5 is the stated bar, not honesty: this Q2 gives 2.0 on these seeds
# (bench/bench_gps_gap.py --scale, 10 seeds: 1.5-2.4), the old one 4.1 (fails).
OVERSTATE = 2.5
SEEDS = (1, 2)


@pytest.fixture(scope="module")
def gaps():
    track = load_track(default_track_path())
    out = []
    for seed in SEEDS:
        race, start = gap_race(track, seed, GAP, laps=1, start=START)
        tel = telemetry_from_frame(with_scale_errors(race.telemetry, seed), track, f"seed {seed} gap")
        problem = estimate.build_problem(tel, None, SensorSpecs(), "robust")
        est = estimate.run_variants(problem, [VARIANT_BY_KEY["filter1"]])["filter1"]
        out.append(gap_errors(est, race, start + AT))
    return [np.concatenate(a) for a in zip(*out, strict=True)]


def test_the_gap_sigma_bounds_the_real_error(gaps):
    err, sigma, nees = gaps
    assert np.all(nees < chi2.ppf(0.999, 2)), nees  # every sample inside its 99.9 % ellipse


def test_the_gap_sigma_does_not_overstate_the_real_error(gaps):
    err, sigma, _ = gaps
    ratio = np.sqrt(np.mean(sigma**2)) / np.sqrt(np.mean(err**2))
    assert ratio < OVERSTATE, (ratio, err, sigma)
