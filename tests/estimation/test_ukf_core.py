"""Guards of the sigma-point filter maths (estimation/ukf.py): KF equivalence, filterpy equivalence,
sigma point rules, positive-definite fallback, AHRS unscented transform."""

import numpy as np
import pytest
from filterpy.kalman import JulierSigmaPoints, UnscentedKalmanFilter

from estimation import measurements as ms
from estimation import model, ukf
from estimation.linalg import robust_sqrt
from tests.support.est_flight import SIG_EULER, filter_setup, make_flight


def _linear_problem(seed=0, steps=60):
    """Constant-velocity 2-D target: x = [px py vx vy], input noise on the acceleration."""
    rng = np.random.default_rng(seed)
    dt = 0.1
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    G = np.array([[0.5 * dt**2, 0], [0, 0.5 * dt**2], [dt, 0], [0, dt]])
    Q1 = np.diag([0.3, 0.2])
    Q2 = np.diag([1e-3, 2e-3, 1e-2, 5e-3])
    H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [1.0, 0, 0, 1.0]])
    R = np.diag([0.5, 0.7, 0.3])
    ys = rng.normal(0, 3, (steps, 3))
    return F, G, Q1, Q2, H, R, ys


def test_ukf_equals_kalman_filter_on_linear_gaussian_problem_to_1e_10():
    F, G, Q1, Q2, H, R, ys = _linear_problem()
    for rule in (ukf.CUBATURE, ukf.SigmaRule("unscented", alpha=0.8, beta=2.0, kappa=1.0)):
        x_kf, P_kf = np.array([1.0, -2.0, 0.5, 0.3]), np.diag([2.0, 1.0, 0.5, 0.4])
        x_u, P_u = x_kf.copy(), P_kf.copy()
        for k, y in enumerate(ys):
            x_kf = F @ x_kf
            P_kf = F @ P_kf @ F.T + G @ Q1 @ G.T + Q2
            x_u, P_u = ukf.propagate(x_u, P_u, lambda X, W: X @ F.T + W @ G.T, Q1, Q2, rule)
            np.testing.assert_allclose(x_u, x_kf, atol=1e-10)
            np.testing.assert_allclose(P_u, P_kf, atol=1e-10)
            if k % 3 == 2:  # measurements at every third step only
                continue
            S = H @ P_kf @ H.T + R
            K = P_kf @ H.T @ np.linalg.inv(S)
            x_kf = x_kf + K @ (y - H @ x_kf)
            P_kf = P_kf - K @ S @ K.T
            y_hat, P_yy, P_xy = ukf.predict_measurements(x_u, P_u, [lambda X: X @ H.T], rule)
            x_u, P_u, _ = ukf.data_assimilation(x_u, P_u, y, y_hat, P_yy + R, P_xy, normalize=False)
            np.testing.assert_allclose(x_u, x_kf, atol=1e-10)
            np.testing.assert_allclose(P_u, P_kf, atol=1e-10)


def test_cubature_equals_unscented_with_unit_alpha_zero_kappa():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(5, 5))
    P = A @ A.T + np.eye(5)
    x = rng.normal(size=5)
    f = lambda X, W: np.sin(X) * X[:, :1] + X**2  # noqa: E731  nonlinear
    a = ukf.propagate(x, P, f, None, None, ukf.CUBATURE)
    b = ukf.propagate(x, P, f, None, None, ukf.SigmaRule("unscented", 1.0, 0.0, 0.0))
    np.testing.assert_allclose(a[0], b[0], atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], atol=1e-12)


def test_sigma_points_reproduce_mean_and_covariance():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(16, 16))
    P = A @ A.T
    x = rng.normal(size=16)
    for rule in (ukf.CUBATURE, ukf.SigmaRule("unscented", 0.5, 2.0, 0.0)):
        X, wm, wc = ukf.sigma_points(x, P, rule)
        assert X.shape == (2 * 16 + (rule.kind == "unscented"), 16)
        np.testing.assert_allclose(wm @ X, x, atol=1e-10)
        D = X - x
        np.testing.assert_allclose((D.T * wc) @ D, P, atol=1e-9)


def test_robust_sqrt_falls_back_on_indefinite_matrix_without_nan():
    P = np.diag([4.0, 1.0, 0.0, -1e-14])  # singular and slightly indefinite (round-off)
    S = robust_sqrt(P)
    assert np.all(np.isfinite(S))
    np.testing.assert_allclose(S @ S.T, np.diag([4.0, 1.0, 0.0, 0.0]), atol=1e-10)
    x, Pn = ukf.propagate(np.zeros(4), P, lambda X, W: 2.0 * X, None, None)
    assert np.all(np.isfinite(Pn)) and np.all(np.linalg.eigvalsh(Pn) > -1e-10)


def test_ahrs_unscented_covariance_matches_monte_carlo():
    rng = np.random.default_rng(3)
    euler = np.array([[0.7, -0.3, 2.5]])
    cov = np.diag([0.02, 0.01, 0.03]) ** 2
    q_m, R = ms.euler_to_quaternion_ut(euler, cov)
    samples = rng.multivariate_normal(euler[0], cov, 200_000)
    qs = model.euler_to_quaternion(samples[:, 0], samples[:, 1], samples[:, 2])
    qs *= np.sign(qs @ q_m[0])[:, None]
    C = np.cov(qs.T)
    # tangent part (the attitude information): equal to the Monte Carlo covariance within its sampling
    # error (~ sqrt(2/n) * variance scale per entry; 6 sigma of it)
    T = np.eye(4) - np.outer(q_m[0], q_m[0])
    tol = 6 * np.sqrt(2 / samples.shape[0]) * np.max(np.diag(C))
    np.testing.assert_allclose(T @ R[0] @ T, T @ C @ T, atol=tol + 1e-9)
    # radial part (no attitude information): the mean tangent variance, not the ~0 of the samples
    # (up to the second-order radial spread of the UT, ~ variance^2: relative 1e-3 here)
    assert np.isclose(q_m[0] @ R[0] @ q_m[0], np.trace(T @ R[0] @ T) / 3.0, rtol=1e-2)
    np.testing.assert_allclose(np.linalg.norm(q_m), 1.0)


def test_quaternion_measurement_sign_is_resolved_against_prediction():
    from estimation.filters import run_ukf

    flight = make_flight(4.0)
    x0, P0, Q1, Q2 = filter_setup(flight)
    plus = ms.ahrs_stream(flight.t_u, flight.euler, SIG_EULER)
    minus = ms.MeasurementStream("ahrs", plus.times, -plus.values, plus.R, model.h_quaternion, quaternion=True)
    a = run_ukf(flight.t_u, flight.u, [plus], x0, P0, Q1, Q2)
    b = run_ukf(flight.t_u, flight.u, [minus], x0, P0, Q1, Q2)
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)


# ---- filterpy equivalence on the 16-state model -------------------------------------------


def _hx_for(streams_present):
    return lambda x: np.concatenate([s.h(x) for s in streams_present])


@pytest.fixture(scope="module")
def flight4():
    return make_flight(4.2)


def test_ukf_equals_filterpy_ukf_on_16_state_model_over_200_steps(flight4):
    """Additive-noise form (Q1 = None), same points (Julier kappa=0 = cubature + zero-weight centre),
    quaternion renormalisation switched off (filterpy adds K nu without a hook)."""
    f = flight4
    x0, P0, _, Q2 = filter_setup(f)
    streams = f.streams()
    by_time = {}
    for s in streams:
        for j, t in enumerate(s.times):
            by_time.setdefault(round(float(t), 9), []).append((s, j))
    fp = UnscentedKalmanFilter(16, 4, 0.02, hx=None, fx=None, points=JulierSigmaPoints(16, kappa=0.0))
    fp.x, fp.P, fp.Q = x0.copy(), P0.copy(), Q2.copy()
    x, P = x0.copy(), P0.copy()
    for k in range(200):
        u0, u1 = f.u[k], f.u[k + 1]
        fp.predict(dt=0.02, fx=lambda s, dt, a, b: model.rk4_step(s, a, b, dt), a=u0, b=u1)
        x, P = ukf.forecast(x, P, u0, u1, 0.02, None, Q2, normalize=False)
        items = [it for it in by_time.get(round(float(f.t_u[k + 1]), 9), []) if it[0].name != "gps"]
        if k % 4 == 3:  # every 4th step TAS only: the measurement dimension varies
            items = [(s, j) for s, j in items if s.name == "tas"]
        if k % 10 == 9:  # a GPS fix every 10th step (stamp irrelevant for the equivalence)
            items.append((streams[-1], k // 10))
        if items:
            present = [s for s, _ in items]
            y = np.concatenate([s.values[j] for s, j in items])
            R = np.zeros((y.size, y.size))
            o = 0
            for s, j in items:
                R[o : o + s.dim, o : o + s.dim] = s.R[j]
                o += s.dim
            fp.update(y, R=R, hx=_hx_for(present))
            y_hat, P_yy, P_xy = ukf.predict_measurements(x, P, [s.h for s in present])
            x, P, _ = ukf.data_assimilation(x, P, y, y_hat, P_yy + R, P_xy, normalize=False)
        np.testing.assert_allclose(x, fp.x, atol=1e-8, rtol=0)
        np.testing.assert_allclose(P, fp.P, atol=1e-8, rtol=0)
