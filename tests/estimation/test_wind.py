"""Wind states (estimation.model.WIND): the pitot's TAS as airspeed, dead reckoning in a steady crosswind."""

import numpy as np
import pytest
from scipy.stats import chi2

from estimation import measurements as ms
from estimation import model
from estimation.filters import FilterConfig, run_filter
from tests.support import est_flight as ef

WIND = np.array([0.0, 8.0])  # m/s, a steady crosswind (the flight starts heading ~north)
GPS_END = 20.0  # s: GPS until here (after ~140 deg of turn), then 15 s without
WALK = 0.087**2 * 0.02  # wind random walk per Q2 period (SensorSpecs.wind_walk)
CHI2_99 = chi2.ppf(0.99, 2)


@pytest.fixture(scope="module")
def runs():
    f = ef.make_flight(35.0, seed=3, wind=WIND)
    x0, P0, Q1, Q2 = ef.filter_setup(f, seed=4)
    keep = f.t_gps < GPS_END
    base = [ms.ahrs_stream(f.t_u, f.euler, ef.SIG_EULER), ms.baro_stream(f.t_u, f.baro, ef.SIG_BARO),
            ms.gps_stream(f.t_gps[keep], f.gps[keep], ef.SIG_GPS)]
    # without wind states: TAS as ground speed, R inflated by the rms along-track wind (the 16-state model)
    plain = run_filter(f.t_u, f.u, base + [ms.tas_stream(f.t_u, f.tas, ef.SIG_TAS, wind_sigma=8.0 / np.sqrt(2))],
                       x0, P0, Q1, Q2)
    xw, Pw, Qw = ef.with_wind_states(x0, P0, Q2, wind_sigma=8.0, wind_walk_var=WALK)
    wind = run_filter(f.t_u, f.u, base + [ms.tas_stream(f.t_u, f.tas, ef.SIG_TAS, wind_sigma=0.0)], xw, Pw, Q1, Qw,
                      config=FilterConfig(Q2=Qw))
    return f, plain, wind


def _horizontal(f, res):
    m = res.time > GPS_END
    d = res.x[m, 7:9] - f.truth_fn(res.time[m])[:, 7:9]
    nees = np.einsum("ki,kij,kj->k", d, np.linalg.inv(res.P[m, 7:9, 7:9]), d)
    return np.hypot(d[:, 0], d[:, 1]), nees


def test_dead_reckoning_in_a_crosswind_drifts_several_times_less_with_wind_states_and_inside_its_ellipse(runs):
    f, plain, wind = runs
    err_plain, nees_plain = _horizontal(f, plain)
    err_wind, nees_wind = _horizontal(f, wind)
    assert wind.x.shape[1] == model.N_STATE_WIND and plain.x.shape[1] == model.N_STATE
    assert err_plain[-1] > 8.0  # the crosswind's drift over 15 s without GPS
    assert 4.0 * err_wind[-1] < err_plain[-1]
    assert 4.0 * np.sqrt(np.mean(err_wind**2)) < np.sqrt(np.mean(err_plain**2))
    assert np.all(nees_wind < CHI2_99)  # every sample of the outage inside its 0.99 ellipse
    assert nees_plain.max() > CHI2_99  # the old model is not: the wind's drift is not in its P


def test_estimated_wind_is_within_its_sigma_of_the_truth_once_a_turn_made_it_observable(runs):
    f, _, wind = runs
    k0 = np.searchsorted(wind.time, 1.0)  # heading ~north: the crosswind barely changes the airspeed
    k = np.searchsorted(wind.time, GPS_END) - 1  # after ~140 deg of turn with GPS
    sig0 = np.sqrt(np.diag(wind.P[k0][model.WIND, model.WIND]))
    sig = np.sqrt(np.diag(wind.P[k][model.WIND, model.WIND]))
    err = wind.x[k, model.WIND] - WIND
    assert sig0[1] > 3.0  # the crosswind is not yet observable
    assert np.all(sig < 0.5)
    assert np.all(np.abs(err) < 2.0 * sig)
    assert err @ np.linalg.solve(wind.P[k][model.WIND, model.WIND], err) < CHI2_99
    assert np.all(np.isfinite(wind.x)) and np.all(np.isfinite(wind.P))


def test_h_tas_is_the_airspeed_with_wind_states_and_the_ground_speed_without():
    x = np.zeros(model.N_STATE_WIND)
    x[model.VEL] = [70.0, 0.0, 0.0]
    x[model.QUAT] = model.euler_to_quaternion(0.0, 0.0, np.pi / 2)  # heading east
    x[model.WIND] = [0.0, -10.0]  # a 10 m/s headwind (the air moves west)
    assert model.h_tas(x)[0] == pytest.approx(80.0)
    assert model.h_tas(x[: model.N_STATE])[0] == pytest.approx(70.0)
    x[model.WIND] = [10.0, 0.0]  # crosswind: sqrt(70^2 + 10^2)
    assert model.h_tas(x)[0] == pytest.approx(np.hypot(70.0, 10.0))
