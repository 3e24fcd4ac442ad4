"""The Monte Carlo's sensors from the specs (pipeline.sim.spec_noise): a spec value moves the simulated noise."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import quad

from estimation import model
from pipeline.errors import RacepathError
from pipeline.io.sensor_specs import SensorSpecs
from pipeline.io.track import default_track_path, load_track
from pipeline.sim import sensors as sim_sensors
from pipeline.sim.race import simulate_race
from pipeline.sim.scenario import ImuConfig, Scenario
from pipeline.sim.spec_noise import GUST_BAND, gust_periods, scenario_from_specs

CLEAN = dataclasses.replace(Scenario(), gps=dataclasses.replace(Scenario().gps, windows=()))  # no unreliable GPS
NO_SCALE = {"accel_scale_error": 0.0}  # the accelerometer residual is then bias + white noise


def _residual_std(race) -> dict:
    """Sample std of each sensor's white error: measured minus truth minus the race's slow errors."""
    tel, truth = race.telemetry, race.truth
    imu = tel.dropna(subset=["ax"]).reset_index(drop=True)
    assert np.allclose(imu["time"], truth["time"])
    out = {"accel": np.std(imu["ax"] - truth["A_x"] - truth["b_Ax"]),
           "gyro": np.std(imu["p"] - truth["p"] - truth["b_p"])}
    sel = imu["roll"].notna().to_numpy()
    euler = model.quaternion_to_euler(truth[["e0", "e1", "e2", "e3"]].to_numpy()[sel])
    for i, name in enumerate(("roll", "pitch", "yaw")):
        d = imu[name].to_numpy()[sel] - euler[:, i] - truth[f"ahrs_err_{name}"].to_numpy()[sel]
        out[name] = np.degrees(np.std(np.angle(np.exp(1j * d))))
    out["baro"] = np.std((imu["baro_alt"] + truth["z_E"] - truth["baro_drift"]).dropna())
    out["tas"] = np.std((imu["tas"] - truth["tas"]).dropna())
    g = race.gps
    out["gps"] = np.std(np.r_[g["meas_north"] - g["north"], g["meas_east"] - g["east"]])
    out["gps_vertical"] = np.std(g["meas_down"] - g["down"])
    return out, {"accel": len(imu), "gyro": len(imu), "roll": sel.sum(), "pitch": sel.sum(), "yaw": sel.sum(),
                 "baro": sel.sum(), "tas": sel.sum(), "gps": 2 * len(g), "gps_vertical": len(g)}


def _expected(specs: SensorSpecs, rate: float) -> dict:
    """Each sensor's white sigma as the filters read it: the IMU's from the input noise Q1 the filters use."""
    Q1 = specs.Q1(rate)
    return {"accel": np.sqrt(Q1[0, 0]), "gyro": np.sqrt(Q1[3, 3]),
            "roll": specs.ahrs_roll_pitch, "pitch": specs.ahrs_roll_pitch, "yaw": specs.ahrs_yaw,
            "baro": specs.baro, "tas": specs.tas, "gps": specs.gps, "gps_vertical": specs.gps_vertical}


@pytest.mark.parametrize("factor", [1.0, 2.0])
def test_each_sensors_white_noise_is_the_specs(factor):
    """Every sigma of the specs x factor: each residual's sample std within 5 standard errors of it.

    The sample std of n Gaussian draws has a relative standard error 1/sqrt(2 n): 1.5 % for the
    ~2000 samples of a lap at 50 Hz, 3.4 % for its ~420 GPS axis-samples; a factor 2 is 30+ of them.
    """
    base = SensorSpecs(**NO_SCALE)
    names = ("accel_noise_density", "gyro_noise_density", "ahrs_roll_pitch", "ahrs_yaw", "baro", "tas", "gps",
             "gps_vertical")
    specs = dataclasses.replace(base, **{k: getattr(base, k) * factor for k in names})
    track = load_track(default_track_path())
    race = simulate_race(track, scenario_from_specs(specs, CLEAN, np.random.default_rng(4)), seed=9, laps=1)
    measured, n = _residual_std(race)
    for key, want in _expected(specs, CLEAN.imu.rate).items():
        assert abs(measured[key] / want - 1.0) < 5.0 / np.sqrt(2.0 * n[key]), (key, measured[key], want)


def test_the_per_race_constants_are_drawn_from_the_specs_sigmas():
    """Over 2000 races the sample std of each per-race constant is its spec's 1 sigma (5 standard errors: 8 %)."""
    specs = SensorSpecs(accel_bias_turn_on=0.3, gyro_bias_turn_on=0.01, ahrs_turn_error=7.0, baro_offset=3.0,
                        baro_drift=0.02, wind_speed=4.0)
    rng = np.random.default_rng(0)
    draws = [scenario_from_specs(specs, Scenario(), rng) for _ in range(2000)]
    tol = 5.0 / np.sqrt(2.0 * 2000)
    for values, want in [([s.imu.accel_bias for s in draws], specs.accel_bias_turn_on),
                         ([s.imu.gyro_bias for s in draws], specs.gyro_bias_turn_on),
                         ([s.ahrs.turn_error for s in draws], specs.ahrs_turn_error),
                         ([s.baro.offset for s in draws], specs.baro_offset),
                         ([s.baro.drift for s in draws], specs.baro_drift),
                         ([s.wind.steady[:2] for s in draws], specs.wind_speed)]:
        values = np.asarray(values, float).reshape(len(draws), -1)
        assert np.all(np.abs(np.std(values, axis=0) / want - 1.0) < tol), (want, np.std(values, axis=0))
    s = draws[0]
    assert (s.ahrs.turn_threshold, s.ahrs.turn_full, s.ahrs.time_constant) == (2.0, 6.0, 3.0)
    assert s.imu.accel_scale_error == specs.accel_scale_error and s.wind.gust_std == specs.wind_gust
    assert s.gps.windows == Scenario().gps.windows  # the study's faults stay the scenario's


def test_the_accelerometer_scale_error_is_drawn_per_race_with_the_configured_sigma():
    """(I + E) f with E's entries N(0, s^2): over 400 races the x error of a 10 g body-z force has std s x 10 g."""
    s, f = 0.01, np.array([[0.0, 0.0, -98.0]])
    cfg = ImuConfig(accel_noise=0.0, gyro_noise=0.0, accel_bias=(0, 0, 0), accel_bias_walk=0.0,
                    gyro_bias_walk=0.0, accel_scale_error=s)
    err = np.array([sim_sensors.imu(np.zeros(1), f, np.zeros((1, 3)), cfg, np.random.default_rng(i))[0][0, :3] - f[0]
                    for i in range(400)])
    assert np.all(np.abs(np.std(err, axis=0) / (s * 98.0) - 1.0) < 5.0 / np.sqrt(800))
    plain = dataclasses.replace(cfg, accel_scale_error=0.0)
    assert np.all(sim_sensors.imu(np.zeros(1), f, np.zeros((1, 3)), plain, np.random.default_rng(0))[0][0, :3] == f)


def test_the_gust_periods_hold_the_band_of_the_gauss_markov_variance():
    """The Gauss-Markov spectrum 4 tau / (1 + (2 pi f tau)^2) integrated between the periods' frequencies."""
    tau = 1.7
    shortest, longest = gust_periods(tau)
    density = lambda f: 4.0 * tau / (1.0 + (2.0 * np.pi * f * tau) ** 2)  # noqa: E731 (one-sided, unit variance)
    inside = quad(density, 1.0 / longest, 1.0 / shortest)[0]
    assert inside == pytest.approx(GUST_BAND[1] - GUST_BAND[0], rel=1e-6)
    assert quad(density, 0.0, np.inf)[0] == pytest.approx(1.0, rel=1e-6)


@pytest.mark.parametrize(("values", "key"), [({"wind_gust_length": 0.0}, "wind_gust_length"),
                                             ({"ahrs_turn_onset": 6.0, "ahrs_turn_full": 6.0}, "ahrs_turn_full")])
def test_specs_the_simulator_cannot_follow_are_one_clear_error(values, key):
    with pytest.raises(RacepathError, match=key):
        scenario_from_specs(SensorSpecs(**values), Scenario(), np.random.default_rng(0))
