"""Guards that the compiled kernels (estimation/fastukf.py) compute the numpy path's numbers."""

import dataclasses

import numpy as np
import pytest

from estimation import fastukf, ukf
from estimation import measurements as ms
from estimation.filters import FilterConfig, run_filter
from estimation.measurement_models import nonlinear
from tests.support.est_flight import filter_setup, make_flight, with_wind_states

pytestmark = pytest.mark.skipif(not fastukf.available(), reason="numba not installed")


@pytest.fixture(scope="module")
def short_flight():
    f = make_flight(4.0, seed=11)
    gps = f.gps.copy()
    gps[f.t_gps > 2.5] += [15.0, 5.0]  # a jump, so that AUKF-CS scales and the IMM switches
    fix = ms.camera_stream([1.5071], f.truth_fn(np.array([1.5071]))[:, 7:9] + 1.0, np.eye(2))  # off-tick
    streams = f.streams(gps=False) + [ms.gps_stream(f.t_gps, gps, 2.0), fix]
    return f, streams, filter_setup(f, seed=12)


@pytest.mark.parametrize("variant", ["ukf", "aukf", "imm"])
def test_numba_backend_equals_numpy_backend(short_flight, variant):
    f, streams, (x0, P0, Q1, Q2) = short_flight
    runs = [
        run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, variant=variant, config=FilterConfig(backend=b))
        for b in ("numpy", "numba")
    ]
    np.testing.assert_allclose(runs[0].x, runs[1].x, atol=1e-9, rtol=0)
    np.testing.assert_allclose(runs[0].P, runs[1].P, atol=1e-9, rtol=0)
    for name in runs[0].innovations:
        np.testing.assert_allclose(runs[0].innovations[name].nu, runs[1].innovations[name].nu, atol=1e-9)
    if variant == "aukf":
        np.testing.assert_allclose(runs[0].s_k, runs[1].s_k, rtol=1e-9)
    if variant == "imm":
        np.testing.assert_allclose(runs[0].model_prob, runs[1].model_prob, atol=1e-9)


def test_compiled_forecast_with_unscented_rule_and_indefinite_covariance_falls_back():
    f = make_flight(1.0)
    x0, P0, Q1, Q2 = filter_setup(f)
    rule = ukf.SigmaRule("unscented", alpha=0.5, beta=2.0, kappa=0.0)
    a = fastukf.forecast(x0, P0, f.u[0], f.u[1], 0.02, Q1, Q2, rule)
    b = ukf.forecast(x0, P0, f.u[0], f.u[1], 0.02, Q1, Q2, rule)
    np.testing.assert_allclose(a[0], b[0], atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], atol=1e-12)
    P_bad = P0.copy()
    P_bad[0, 0] = -1e-12  # not positive definite: the kernel's Cholesky fails, the eigen fallback runs
    a = fastukf.forecast(x0, P_bad, f.u[0], f.u[1], 0.02, Q1, Q2)
    b = ukf.forecast(x0, P_bad, f.u[0], f.u[1], 0.02, Q1, Q2)
    assert np.all(np.isfinite(a[1]))
    np.testing.assert_allclose(a[1], b[1], atol=1e-12)


def test_numba_backend_equals_numpy_backend_backward(short_flight):
    f, streams, (x0, P0, Q1, Q2) = short_flight
    runs = [
        run_filter(f.t_u, f.u, streams, f.truth[-1], P0, Q1, Q2, backward=True, config=FilterConfig(backend=b))
        for b in ("numpy", "numba")
    ]
    np.testing.assert_allclose(runs[0].x, runs[1].x, atol=1e-9, rtol=0)
    np.testing.assert_allclose(runs[0].P, runs[1].P, atol=1e-9, rtol=0)


@pytest.fixture(scope="module")
def windy_flight():
    """The short flight with a steady wind in its TAS, for the 18-state model (wind states)."""
    f = make_flight(4.0, seed=11, wind=(4.0, -6.0))
    gps = f.gps.copy()
    gps[f.t_gps > 2.5] += [15.0, 5.0]
    fix = ms.camera_stream([1.5071], f.truth_fn(np.array([1.5071]))[:, 7:9] + 1.0, np.eye(2))
    streams = [ms.ahrs_stream(f.t_u, f.euler, np.radians(0.5)), ms.tas_stream(f.t_u, f.tas, 0.5, wind_sigma=0.0),
               ms.baro_stream(f.t_u, f.baro, 1.0), ms.gps_stream(f.t_gps, gps, 2.0), fix]
    x0, P0, Q1, Q2 = filter_setup(f, seed=12)
    return f, streams, (*with_wind_states(x0, P0, Q2, wind_sigma=6.0, wind_walk_var=1e-4), Q1)


@pytest.mark.parametrize("variant", ["ukf", "aukf", "imm"])
@pytest.mark.parametrize("backward", [False, True])
def test_numba_backend_equals_numpy_backend_with_wind_states(windy_flight, variant, backward):
    f, streams, (x0, P0, Q2, Q1) = windy_flight
    if backward:  # the backward run starts at the final time
        x0 = np.r_[f.truth[-1], 0.0, 0.0]
    runs = [
        run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, variant=variant, backward=backward,
                   config=FilterConfig(backend=b, Q2=Q2, gate_sigma=5.0))
        for b in ("numpy", "numba")
    ]
    assert runs[0].x.shape == (len(runs[0].time), 18)
    assert np.abs(runs[0].x[-1 if not backward else 0, 16:18] - x0[16:18]).max() > 0.1  # the TAS moved the wind
    np.testing.assert_allclose(runs[0].x, runs[1].x, atol=1e-9, rtol=0)
    np.testing.assert_allclose(runs[0].P, runs[1].P, atol=1e-9, rtol=0)
    for name in runs[0].innovations:
        np.testing.assert_allclose(runs[0].innovations[name].nu, runs[1].innovations[name].nu, atol=1e-9)


def test_a_sensor_with_an_undeclared_model_is_refused_by_the_compiled_backend_and_runs_in_numpy(short_flight):
    # a new sensor whose h is a plain function: the old code dropped every vector holding it to numpy silently
    f, streams, (x0, P0, Q1, Q2) = short_flight
    speed = ms.MeasurementStream("groundspeed", f.t_gps, np.full(len(f.t_gps), 80.0), np.eye(1),
                                 lambda x: np.linalg.norm(x[..., 0:2], axis=-1, keepdims=True))
    with pytest.raises(ValueError, match="stream 'groundspeed'.*not a declared measurement model.*backend='numpy'"):
        run_filter(f.t_u, f.u, streams + [speed], x0, P0, Q1, Q2, config=FilterConfig(backend="numba"))
    from estimation import smoother

    with pytest.raises(ValueError, match="stream 'groundspeed'"):
        smoother.smooth("ukf", f.t_u, f.u, streams + [speed], x0, P0, Q1, Q2, config=FilterConfig(backend="numba"))
    # declared as nonlinear but without a kernel: refused too, by name
    undeclared = nonlinear("groundspeed", speed.h, 1)
    with pytest.raises(ValueError, match="'groundspeed' has no compiled kernel"):
        run_filter(f.t_u, f.u, streams + [dataclasses.replace(speed, h=undeclared)], x0, P0, Q1, Q2,
                   config=FilterConfig(backend="numba"))
    res = run_filter(f.t_u, f.u, streams + [speed], x0, P0, Q1, Q2, config=FilterConfig(backend="numpy"))
    assert len(res.innovations["groundspeed"].time) == len(f.t_gps)


def test_the_kernels_read_the_declared_rows_of_every_model_of_eq9():
    from estimation import bearing, model

    rows = fastukf.plan((model.h_quaternion, model.h_tas, model.h_gps, model.h_baro, model.h_camera, bearing.MODEL))
    assert list(rows.sel) == [3, 4, 5, 6, -1, 7, 8, 9, 7, 8, -1, -1, -1, -1]
    assert list(rows.sgn) == [1, 1, 1, 1, 1, 1, 1, -1, 1, 1, 1, 1, 1, 1]  # baro = -z_E
    assert list(rows.codes) == [fastukf.COMPILED["tas"], fastukf.COMPILED["bearing"]] and list(rows.quat) == [0]
    x = np.arange(18.0)
    assert np.array_equal(model.h_baro(x), [-9.0]) and np.array_equal(model.h_gps(x[None]), [[7.0, 8.0]])
