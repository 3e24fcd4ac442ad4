"""Sensor specs (pipeline/io/sensor_specs.py): Q1 from noise densities gives the same physics at any IMU rate."""

import numpy as np
import pytest

from estimation import model
from estimation.constants import GRAVITY
from estimation.filters import FilterConfig, run_filter
from pipeline.errors import RacepathError
from pipeline.io.sensor_specs import SensorSpecs, load_specs


def _dead_reckoning_P(rate: float, duration: float = 2.0) -> np.ndarray:
    """Covariance after ``duration`` s of pure dead reckoning (no measurement, no Q2) in level flight."""
    t = np.arange(int(round(duration * rate)) + 1) / rate
    u = np.zeros((len(t), 6))
    u[:, 2] = -GRAVITY  # level, unaccelerated: the accelerometer reads -g along body z
    x0 = np.zeros(model.N_STATE)
    x0[model.VEL] = [70.0, 0.0, 0.0]
    x0[model.QUAT] = [1.0, 0.0, 0.0, 0.0]
    P0 = np.diag(np.r_[np.full(3, 1e-6), np.full(4, 1e-10), np.full(3, 1e-6), np.full(6, 1e-12)])
    res = run_filter(t, u, [], x0, P0, SensorSpecs().Q1(rate), np.zeros((16, 16)), config=FilterConfig())
    return res.P[-1]


def test_q1_from_densities_gives_the_same_dead_reckoning_growth_at_50_and_200_hz():
    P50, P200 = _dead_reckoning_P(50.0), _dead_reckoning_P(200.0)
    for block in (model.VEL, model.POS):
        v50, v200 = np.diagonal(P50)[block], np.diagonal(P200)[block]
        np.testing.assert_allclose(v200, v50, rtol=0.05)  # a per-sample Q1 held at 200 Hz gives a quarter
    assert np.diagonal(P50)[model.VEL][0] > 10 * 1e-6  # the input noise did grow it


def test_q1_at_50_hz_is_the_per_sample_datasheet_figure():
    np.testing.assert_allclose(np.diagonal(SensorSpecs().Q1(50.0)), np.r_[np.full(3, 0.1**2), np.full(3, 0.003**2)])


def test_a_specs_file_with_an_unknown_key_names_it(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("accel_noise: 0.1\n")
    with pytest.raises(RacepathError, match="unknown key 'accel_noise'"):
        load_specs(p)
