"""Sensor specs (pipeline/io/sensor_specs.py): Q1 from noise densities gives the same physics at any IMU rate."""

import numpy as np
import pytest

from estimation import model
from estimation.constants import GRAVITY
from estimation.filters import FilterConfig, run_filter
from pipeline.errors import RacepathError
from pipeline.io.sensor_specs import SensorSpecs, load_specs


def _dead_reckoning_P(rate: float, duration: float = 2.0, Q2=None, verr=None) -> np.ndarray:
    """Covariance after ``duration`` s of pure dead reckoning (no measurement, no Q2 unless given) in level
    flight; ``verr`` (sigma, tau): with the velocity-error states (21 states: zero wind, the error at its
    stationary sigma)."""
    t = np.arange(int(round(duration * rate)) + 1) / rate
    u = np.zeros((len(t), 6))
    u[:, 2] = -GRAVITY  # level, unaccelerated: the accelerometer reads -g along body z
    n = model.N_STATE if verr is None else model.N_STATE_VERR
    x0 = np.zeros(n)
    x0[model.VEL] = [70.0, 0.0, 0.0]
    x0[model.QUAT] = [1.0, 0.0, 0.0, 0.0]
    P0 = np.diag(np.r_[np.full(3, 1e-6), np.full(4, 1e-10), np.full(3, 1e-6), np.full(6, 1e-12), np.full(n - 16, 1.0)])
    if verr is not None:
        P0[model.WIND, model.WIND] = 1e-12 * np.eye(2)
        P0[model.VERR, model.VERR] = verr[0] ** 2 * np.eye(3)
    Q2 = np.zeros((n, n)) if Q2 is None else Q2
    res = run_filter(t, u, [], x0, P0, SensorSpecs().Q1(rate), Q2, config=FilterConfig(velocity_error=verr))
    return res.P[-1]


def test_q1_from_densities_gives_the_same_dead_reckoning_growth_at_50_and_200_hz():
    P50, P200 = _dead_reckoning_P(50.0), _dead_reckoning_P(200.0)
    for block in (model.VEL, model.POS):
        v50, v200 = np.diagonal(P50)[block], np.diagonal(P200)[block]
        np.testing.assert_allclose(v200, v50, rtol=0.05)  # a per-sample Q1 held at 200 Hz gives a quarter
    assert np.diagonal(P50)[model.VEL][0] > 10 * 1e-6  # the input noise did grow it


@pytest.mark.parametrize("rate", [25.0, 100.0, 400.0])
def test_the_robust_velocity_error_states_give_the_gauss_markov_position_growth_at_any_logger_rate(rate):
    from estimation.velocity_error import VelocityError, position_variance
    from pipeline.stages.estimate import robust_Q2, velocity_error

    # the attitude walk off: the filter's renormalisation of the quaternion takes a rate-dependent part of any
    # additive quaternion Q2 (measured: 88 % of it kept at 50 Hz, 54 % at 400 Hz; docs/estimation.md)
    specs, T = SensorSpecs(gyro_scale_error=0.0), 4.0
    verr = velocity_error(specs, 70.0)
    Q2 = robust_Q2(specs)
    d50 = np.diagonal(_dead_reckoning_P(50.0, T, Q2, verr))
    d = np.diagonal(_dead_reckoning_P(rate, T, Q2, verr))
    kin = np.r_[model.VEL.start:model.VEL.stop, model.POS.start:model.POS.stop]
    np.testing.assert_allclose(d[kin], d50[kin], rtol=0.05)  # Q2 is per second: unscaled, 400 Hz would be 8 x
    # sigma_v = 2 s V = 2 x 0.005 x 70 = 0.7 m/s, tau = 3 s; the position variance of the integrated Gauss-Markov
    # error 2 sigma^2 tau^2 (t / tau - 1 + exp(-t / tau)) (8.5 m^2 per axis at 4 s), not its long-time bound
    # 2 sigma^2 tau t (11.8 m^2: the position walk the filters carried without the states)
    assert verr == pytest.approx((0.7, 3.0))
    gm = position_variance(T, VelocityError(*verr))
    np.testing.assert_allclose(d[model.POS], gm + 1e-6, rtol=0.02)
    assert gm < 0.75 * 2.0 * 0.7**2 * 3.0 * T
    np.testing.assert_allclose(d[model.VERR], 0.7**2, rtol=1e-9)  # stationary


def test_the_attitude_walk_is_the_gyro_scale_error_over_a_turn():
    from pipeline.stages.estimate import robust_Q2

    specs = SensorSpecs()
    assert specs.attitude_walk() == pytest.approx(2.0 * (0.005 * np.pi) ** 2 / 3.0)  # 2 (s pi)^2 / tau
    assert SensorSpecs(manoeuvre_time=6.0).attitude_walk() == pytest.approx(specs.attitude_walk() / 2.0)
    # a rotation's angle variance per axis is 4 x a quaternion component's: a quarter per component
    np.testing.assert_allclose(np.diagonal(robust_Q2(specs))[model.QUAT], specs.attitude_walk() / 4.0 * 0.02)


def test_q1_at_50_hz_is_the_per_sample_datasheet_figure():
    np.testing.assert_allclose(np.diagonal(SensorSpecs().Q1(50.0)), np.r_[np.full(3, 0.1**2), np.full(3, 0.003**2)])


def test_a_specs_file_with_an_unknown_key_names_it(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("accel_noise: 0.1\n")
    with pytest.raises(RacepathError, match="unknown key 'accel_noise'"):
        load_specs(p)
