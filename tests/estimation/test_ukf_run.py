"""Guards of the UKF run loop (estimation/run.py) on a synthetic flight: accuracy, consistency,
bias convergence, exact-time processing, variable and negative dt, missing and bad data."""

import numpy as np
import pytest
from scipy.stats import chi2

from estimation import consistency, model
from estimation import measurements as ms
from estimation.filters import FilterConfig, paper_Q2, run_filter, run_ukf
from tests.support.est_flight import SIG_GPS, filter_setup, make_flight


@pytest.fixture(scope="module")
def flight():
    return make_flight(20.0, seed=0)


@pytest.fixture(scope="module")
def ukf_run(flight):
    x0, P0, Q1, Q2 = filter_setup(flight)
    return run_ukf(flight.t_u, flight.u, flight.streams(), x0, P0, Q1, Q2, store_predicted=True)


def test_position_error_bounded_while_gps_is_good(flight, ukf_run):
    _, x, P = ukf_run.at_inputs()
    horiz = np.linalg.norm(x[:, 7:9] - flight.truth[:, 7:9], axis=1)[50:]  # after 1 s of convergence
    # the filtered error must beat a single fix: bound = 99.99 % radius of one GPS fix
    assert np.max(horiz) < np.sqrt(chi2.ppf(1 - 1e-4, 2)) * SIG_GPS
    assert np.sqrt(np.mean(horiz**2)) < np.sqrt(2) * SIG_GPS  # rms below the rms of the raw fixes


def test_nees_inside_two_sided_99_percent_band_on_90_percent_of_steps(flight, ukf_run):
    _, x, P = ukf_run.at_inputs()
    test = consistency.nees(flight.truth, x, P)
    assert test.dof == 15
    assert test.fraction_inside >= 0.90


def test_imu_biases_converge_toward_truth(flight, ukf_run):
    _, x, P = ukf_run.at_inputs()
    b_true = flight.truth[0, 10:16]
    err0 = np.abs(x[0, 10:16] - b_true)
    err_end = np.abs(x[-1, 10:16] - b_true)
    sig_end = np.sqrt(np.diag(P[-1])[10:16])
    assert np.all(err_end < 3.0 * sig_end)  # consistent with the final uncertainty
    assert np.all(sig_end < 0.5 * np.sqrt(np.diag(P[0])[10:16]))  # each bias was learnt
    assert np.sum(err_end**2 / sig_end**2) < chi2.ppf(0.999, 6)
    assert np.linalg.norm(err_end[3:]) < 0.2 * np.linalg.norm(err0[3:])  # gyro biases: strong observability


def test_quaternion_stays_unit_and_covariances_symmetric_pd(ukf_run):
    np.testing.assert_allclose(np.linalg.norm(ukf_run.x[:, model.QUAT], axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(ukf_run.P, np.swapaxes(ukf_run.P, 1, 2))
    assert np.all(np.linalg.eigvalsh(ukf_run.P)[:, 0] > 0)


def test_output_at_every_input_stamp_and_every_off_tick_measurement(flight, ukf_run):
    res = ukf_run
    np.testing.assert_array_equal(res.time[res.at_input], flight.t_u)
    off_tick = res.time[~res.at_input]
    np.testing.assert_allclose(off_tick, flight.t_gps, atol=1e-12)  # GPS at +13 ms: its own rows
    assert np.all(res.at_measurement[~res.at_input])
    assert len(res.innovations["gps"].time) == len(flight.t_gps)
    # the predicted estimate differs from the filtered one exactly where something was assimilated
    changed = np.any(res.x_pred != res.x, axis=1)
    np.testing.assert_array_equal(changed, res.at_measurement)


def test_measurement_is_assimilated_at_its_own_time_not_the_nearest_tick(flight):
    """A very precise position fix at t = 10.013 s pins the estimate at 10.013 s; snapping it to the
    10.02 s tick would be wrong by the 7 ms of flight (0.5 m at 70 m/s)."""
    x0, P0, Q1, Q2 = filter_setup(flight)
    t_fix = np.array([10.013])
    truth_fix = flight.truth_fn(t_fix)[:, 7:9]
    fix = ms.camera_stream(t_fix, truth_fix, np.eye(2) * 1e-6)
    res = run_ukf(flight.t_u, flight.u, [fix], x0, P0 * 1e-6, Q1, Q2 * 0)
    row = np.searchsorted(res.time, 10.013)
    assert res.time[row] == 10.013 and not res.at_input[row]
    tick = flight.truth_fn(np.array([10.02]))[:, 7:9]
    assert np.linalg.norm(tick - truth_fix) > 0.4
    assert np.linalg.norm(res.x[row, 7:9] - truth_fix) < 0.01


def test_measurement_exactly_at_an_input_stamp_adds_no_row(flight):
    x0, P0, Q1, Q2 = filter_setup(flight)
    k = 250
    fix = ms.gps_stream(flight.t_u[[k]], flight.truth[[k], 7:9], 1e-3)
    res = run_ukf(flight.t_u[:400], flight.u[:400], [fix], x0, P0, Q1, Q2)
    assert len(res.time) == 400 and res.at_input.all()
    assert res.innovations["gps"].row[0] == k and res.at_measurement[k]
    assert np.linalg.norm(res.x[k, 7:9] - flight.truth[k, 7:9]) < 0.01


def _dead_reckon(t, u, x0):
    x = x0.copy()
    for k in range(len(t) - 1):
        x = model.rk4_step(x, u[k], u[k + 1], t[k + 1] - t[k])
    return x


def test_variable_dt_input_stamps_follow_rk4_on_the_same_grid():
    rng = np.random.default_rng(7)
    f = make_flight(6.0)
    from tests.support.est_flight import true_inputs_and_attitude

    t = np.cumsum(np.r_[0.0, rng.uniform(0.01, 0.03, 250)])
    t = t[t <= 6.0]
    u = true_inputs_and_attitude(t)[0] + np.r_[f.truth[0, 10:16]]
    x0 = f.truth_fn(t[:1])[0]
    res = run_ukf(t, u, [], x0, np.eye(16) * 1e-20, None, np.zeros((16, 16)))
    np.testing.assert_allclose(res.x[-1], _dead_reckon(t, u, x0), atol=1e-8)
    # and the grid is the true path: the model is exact up to input interpolation (dt^2 small)
    assert np.linalg.norm(res.x[-1, 7:10] - f.truth_fn(t[-1:])[0, 7:10]) < 0.05


def test_sub_stepping_at_a_skipped_stamp_equals_the_full_step(flight):
    """A NaN sample between ticks creates a grid point without an update: splitting an RK4 step in two
    changes the result only at the RK4 truncation level, and the NaN is counted."""
    x0, _, _, _ = filter_setup(flight)
    P0 = np.eye(16) * 1e-20
    bad = ms.gps_stream(np.array([1.013, 5.0]), np.array([[np.nan, 0.0], [0.0, 0.0]]), 2.0)
    n = 200
    a = run_ukf(flight.t_u[:n], flight.u[:n], [], x0, P0, None, np.zeros((16, 16)))
    b = run_ukf(flight.t_u[:n], flight.u[:n], [bad], x0, P0, None, np.zeros((16, 16)))
    assert b.n_skipped == 1 and b.skipped["gps"] == 1 and b.n_outside == 1
    np.testing.assert_allclose(b.x[b.at_input], a.x, atol=1e-6)


def test_backward_run_returns_to_start_noise_free():
    f = make_flight(6.0)
    x0 = f.truth[0]
    u = f.u_true + np.r_[x0[10:16]]
    P0 = np.eye(16) * 1e-20
    fwd = run_ukf(f.t_u, u, [], x0, P0, None, np.zeros((16, 16)))
    back = run_ukf(f.t_u, u, [], fwd.x[-1], P0, None, np.zeros((16, 16)), backward=True)
    assert back.direction == -1
    np.testing.assert_allclose(back.time, fwd.time)
    np.testing.assert_allclose(back.x[0], x0, atol=1e-6)
    assert np.linalg.norm(fwd.x[-1, 7:10] - x0[7:10]) > 300  # it really flew somewhere


def test_backward_filter_with_measurements_is_consistent(flight):
    x_end = flight.truth[-1].copy()
    _, P0, Q1, Q2 = filter_setup(flight)
    res = run_ukf(flight.t_u, flight.u, flight.streams(), x_end, P0, Q1, Q2, backward=True)
    _, x, P = res.at_inputs()
    assert np.max(np.linalg.norm(x[:-50, 7:9] - flight.truth[:-50, 7:9], axis=1)) < np.sqrt(
        chi2.ppf(1 - 1e-4, 2)
    ) * SIG_GPS
    # backward innovations are stored in ascending time as well
    assert np.all(np.diff(res.innovations["gps"].time) > 0)


def test_missing_sensors_gps_gap_grows_uncertainty_and_stays_consistent(flight):
    x0, P0, Q1, Q2 = filter_setup(flight)
    keep = (flight.t_gps < 8.0) | (flight.t_gps > 14.0)
    streams = [
        ms.ahrs_stream(flight.t_u, flight.euler, np.radians(0.5)),
        ms.gps_stream(flight.t_gps[keep], flight.gps[keep], SIG_GPS),
    ]  # no TAS, no baro
    res = run_ukf(flight.t_u, flight.u, streams, x0, P0, Q1, Q2)
    assert set(res.innovations) == {"ahrs", "gps"}
    _, x, P = res.at_inputs()
    t = flight.t_u
    gap = (t > 8.0) & (t < 14.0)
    sig = np.sqrt(P[:, 7, 7] + P[:, 8, 8])
    assert sig[gap][-1] > 2 * sig[gap][0]  # dead-reckoning without GPS: uncertainty grows
    err = np.linalg.norm(x[:, 7:9] - flight.truth[:, 7:9], axis=1)
    pos_nees = consistency.nees(flight.truth[:, 7:9], x[:, 7:9], P[:, 7:9, 7:9])
    assert np.mean(pos_nees.values[gap] < chi2.ppf(0.999, 2)) > 0.9
    assert np.max(err[gap]) < 25.0  # a 6 s gap with a 0.1 m/s^2 accelerometer uncertainty


def test_no_measurements_at_all_is_pure_propagation(flight):
    x0, P0, Q1, Q2 = filter_setup(flight)
    res = run_ukf(flight.t_u[:100], flight.u[:100], [], x0, P0, Q1, Q2)
    assert not res.at_measurement.any() and res.innovations == {}
    assert np.all(np.diff(res.P[:, 7, 7]) > 0)


def test_nan_measurement_skipped_and_counted(flight):
    x0, P0, Q1, Q2 = filter_setup(flight)
    gps = flight.gps.copy()
    gps[[3, 7, 8]] = np.nan
    euler = flight.euler.copy()
    euler[10, 1] = np.nan
    streams = [ms.gps_stream(flight.t_gps, gps, SIG_GPS), ms.ahrs_stream(flight.t_u, euler, np.radians(0.5))]
    res = run_ukf(flight.t_u[:300], flight.u[:300], streams, x0, P0, Q1, Q2)
    assert res.skipped == {"gps": 3, "ahrs": 1} and res.n_skipped == 4
    assert 3 not in res.innovations["gps"].index and 10 not in res.innovations["ahrs"].index
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.P))


def test_a_sample_whose_gate_covariance_is_not_finite_is_skipped_and_counted(flight):
    """R_gate (a stream's own gate covariance, the bearings') is screened like R: before, a NaN in it reached the
    gate (the compiled gate then refused the sample uncounted, the Python rows' chi-square test compared NaN)."""
    import dataclasses

    x0, P0, Q1, Q2 = filter_setup(flight)
    gps = ms.gps_stream(flight.t_gps, flight.gps, SIG_GPS)
    R_gate = gps.R.copy()
    R_gate[[4, 9]] = np.nan
    gps = dataclasses.replace(gps, R_gate=R_gate)
    for backend in ("numba", "numpy"):
        res = run_ukf(flight.t_u[:300], flight.u[:300], [gps], x0, P0, Q1, Q2,
                      config=FilterConfig(gate_sigma=5.0, backend=backend))
        assert res.skipped == {"gps": 2}, backend
        assert 4 not in res.innovations["gps"].index and 9 not in res.innovations["gps"].index
        assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.P))


def test_wrong_shapes_raise_clear_value_errors(flight):
    x0, P0, Q1, Q2 = filter_setup(flight)
    t, u = flight.t_u[:50], flight.u[:50]
    cases = [
        (dict(u=u[:, :5]), "u must have shape"),
        (dict(t_u=t[:, None]), "t_u must have shape"),
        (dict(t_u=t[::-1].copy()), "strictly increasing"),
        (dict(x0=x0[:15]), "x0 must be"),
        (dict(P0=P0[:, :15]), "P0 must be"),
        (dict(Q1=np.eye(5)), "Q1 must be"),
        (dict(Q2=np.full((16, 16), np.nan)), "Q2 must be"),
        (dict(variant="ekf"), "variant must be"),
    ]
    for change, message in cases:
        kw = dict(t_u=t, u=u, streams=[], x0=x0, P0=P0, Q1=Q1, Q2=Q2)
        kw.update(change)
        with pytest.raises(ValueError, match=message):
            run_filter(**kw)
    with pytest.raises(ValueError, match="values must have shape"):
        ms.gps_stream(np.arange(3.0), np.zeros((4, 2)), 1.0)
    with pytest.raises(ValueError, match="R must have shape"):
        ms.MeasurementStream("gps", np.arange(3.0), np.zeros((3, 2)), np.eye(3), model.h_gps)
    with pytest.raises(ValueError, match="h returns shape"):
        ms.MeasurementStream("gps", np.arange(3.0), np.zeros((3, 3)), np.eye(3), model.h_gps)
    with pytest.raises(ValueError, match="Euler angles must have shape"):
        ms.ahrs_stream(np.arange(3.0), np.zeros((3, 2)), 0.01)


def test_paper_defaults_in_config():
    cfg = FilterConfig()
    d = np.diag(paper_Q2())
    np.testing.assert_array_equal(d[:3], [1, 1, 64e-4])
    np.testing.assert_array_equal(d[3:7], 16e-6)
    np.testing.assert_array_equal(d[7:10], 0.5)
    np.testing.assert_array_equal(d[10:13], 4e-6)
    np.testing.assert_array_equal(d[13:16], 1e-10)
    np.testing.assert_array_equal(cfg.P0, 5 * cfg.Q2)
    assert cfg.sigma.kind == "cubature" and cfg.aukf_window == 10


def test_camera_fix_during_gps_outage_pulls_the_position_back(flight):
    x0, P0, Q1, Q2 = filter_setup(flight)
    keep = flight.t_gps < 6.0
    t_fix = np.array([11.0071])  # between IMU ticks
    truth_fix = flight.truth_fn(t_fix)[:, 7:9]
    cov = np.array([[1.0, 0.3], [0.3, 0.5]])
    fix = ms.camera_stream(t_fix, truth_fix + np.array([0.5, -0.4]), cov)
    base = flight.streams(gps=False) + [ms.gps_stream(flight.t_gps[keep], flight.gps[keep], SIG_GPS)]
    without = run_ukf(flight.t_u, flight.u, base, x0, P0, Q1, Q2)
    with_fix = run_ukf(flight.t_u, flight.u, base + [fix], x0, P0, Q1, Q2, store_predicted=True)
    row = int(np.searchsorted(with_fix.time, t_fix[0]))
    err_pred = np.linalg.norm(with_fix.x_pred[row, 7:9] - truth_fix[0])
    err_post = np.linalg.norm(with_fix.x[row, 7:9] - truth_fix[0])
    assert err_pred > 3.0 and err_post < 0.5 * err_pred  # 5 s of dead reckoning, then one fix
    S = with_fix.innovations["camera"].S[0]
    assert np.all(np.linalg.eigvalsh(S - cov) > 0)  # S = P_yy + R, the fix's own 2x2 covariance
    # later estimates benefit too (the fix also corrected the velocity)
    def late_error(res):
        late = res.time > 13.0
        return np.mean(np.linalg.norm(res.x[late, 7:9] - flight.truth_fn(res.time[late])[:, 7:9], axis=1))

    assert late_error(with_fix) < late_error(without)


def test_public_grid_and_engine_reproduce_run_filter(flight):
    from estimation.engines import make_engine
    from estimation.grid import build_grid
    from estimation.steps import make_steps

    x0, P0, Q1, Q2 = filter_setup(flight)
    n = 120
    streams = flight.streams()
    cfg = FilterConfig()
    ref = run_filter(flight.t_u[:n], flight.u[:n], streams, x0, P0, Q1, Q2, variant="aukf", config=cfg)
    g = build_grid(flight.t_u[:n], flight.u[:n], streams, cfg)
    engine = make_engine("aukf", x0, P0, cfg, make_steps(cfg.backend, Q1, Q2))
    skipped = {s.name: 0 for s in streams}
    xs = []
    for r in range(len(g.time)):
        if r:
            engine.forecast(*g.step(r - 1, r))
        vec = g.measurement(r, streams, skipped)
        if vec is not None:
            engine.assimilate(g.time[r], vec)
        xs.append(engine.state()[0].copy())
    np.testing.assert_array_equal(g.time, ref.time)
    np.testing.assert_allclose(np.array(xs), ref.x, atol=1e-12)
    np.testing.assert_allclose(engine.s_k, ref.s_k)
