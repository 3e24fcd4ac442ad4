"""Smoother 4's covariance holds a flight whose IMU has the specs' scale and cross-axis error (docs/graph.md,
"IMU scale error").

One lap of the default track with clean GPS and the sensors drawn from the specs (``sim_noise: specs``,
pipeline.sim.spec_noise: the accelerometer measures (I + E) f, E per entry N(0, 0.5 %^2)), camera fixes from
the truth (the Monte Carlo's).  With the scale error as a walk of the bias states the 0.99 ellipses hold the
truth and the horizontal NEES is about its 2 dof; without it (the graph before, the same race) the ellipses
are too small.  The walks enter the marginals only (a consider covariance): the path is the same.
"""

import numpy as np
import pytest
from scipy.stats import chi2

from pipeline.io.sensor_specs import SensorSpecs
from pipeline.io.telemetry import telemetry_from_frame
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import simulate_race
from pipeline.sim.scenario import parse_scenario
from pipeline.sim.spec_noise import scenario_from_specs
from pipeline.stages import estimate, graph_variant, monte_carlo
from pipeline.stages.job import truth_from_race

SEED = 102  # one race of the Monte Carlo's seeds (101-130); before the fix its coverage was 0.84


def test_the_scale_error_walks_are_the_specs_gauss_markov_increments():
    specs = SensorSpecs()
    acc, gyro = graph_variant.scale_error_walks(specs, 80.0)
    sigma_v, tau = 2 * 0.005 * 80.0, 3.0  # 0.8 m/s: a 180 deg turn's velocity change x the scale error
    assert acc == pytest.approx(2 * (sigma_v / tau) ** 2 / tau)  # 0.047 (m/s^2)^2/s
    assert gyro == pytest.approx(2 * (0.005 * np.pi / tau) ** 2 / tau)
    acc2, gyro2 = graph_variant.scale_error_walks(specs, 160.0)
    assert acc2 == pytest.approx(4 * acc) and gyro2 == pytest.approx(gyro)  # the velocity change scales with V
    none = SensorSpecs(accel_scale_error=0.0, gyro_scale_error=0.0)
    assert graph_variant.scale_error_walks(none, 80.0) == (0.0, 0.0)
    # manoeuvre_time 0 is valid specs (the filters then carry no velocity-error states): no walk, no
    # ZeroDivisionError (before: Smoother 4 failed with an internal error, every race of a batch after minutes)
    assert graph_variant.scale_error_walks(SensorSpecs(manoeuvre_time=0.0), 80.0) == (0.0, 0.0)


@pytest.fixture(scope="module")
def flight():
    track = load_track(default_track_path())
    specs = SensorSpecs()
    scen = scenario_from_specs(specs, parse_scenario({"gps": {"windows": []}}), np.random.default_rng([SEED, 13]))
    assert scen.imu.accel_scale_error == specs.accel_scale_error
    race = simulate_race(track, scen, seed=SEED, laps=1)
    tel = telemetry_from_frame(race.telemetry, race.track, "test")
    fixes = monte_carlo.fixes_from_truth(race, np.random.default_rng([SEED, 7]))
    return estimate.build_problem(tel, fixes, specs), truth_from_race(race)


def _horizontal(problem, truth, **config):
    res = graph_variant.run_graph(problem, True, **config)
    t = np.arange(np.ceil(truth.time[0]), truth.time[-1], 0.1)
    t = t[(t >= res.time[0]) & (t <= res.time[-1])]
    pos = np.stack([np.interp(t, res.time, res.x[:, 7 + i]) for i in range(2)], axis=1)
    e = pos - np.stack([np.interp(t, truth.time, truth.ned[:, i]) for i in range(2)], axis=1)
    P = np.stack([np.stack([np.interp(t, res.time, res.P_pos[:, i, j]) for j in range(2)], -1) for i in range(2)], -2)
    nees = np.einsum("ki,ki->k", e, np.linalg.solve(P, e[..., None])[..., 0])
    return float(np.mean(nees <= chi2.ppf(0.99, 2))), float(np.mean(nees)), float(np.sqrt(np.mean(np.sum(e**2, 1))))


def test_the_graph_covariance_holds_a_flight_with_an_imu_scale_error(flight):
    problem, truth = flight
    assert problem.specs is not None
    coverage, nees, rmse = _horizontal(problem, truth)
    old_coverage, old_nees, old_rmse = _horizontal(problem, truth, scale_walk_acc=0.0, scale_walk_gyro=0.0)
    assert coverage >= 0.97, (coverage, nees)
    assert 0.5 < nees < 3.0  # 2 dof; a credible covariance, neither overconfident nor an inflated one
    assert old_coverage < 0.95 and old_nees > 3.0  # the graph without the walks: the ellipses were too small
    assert rmse == old_rmse < 1.0  # a consider covariance: the solve, hence the path, is the same to the bit
