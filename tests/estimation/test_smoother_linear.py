"""Linear-Gaussian guards of the two-filter combination (eq. 17-18): on a linear model the
Fraser-Potter two-filter smoother, the RTS smoother and batch least squares are the same
estimator, so they must agree to round-off."""

import numpy as np
import pytest
from scipy.linalg import expm

from tests.support import linear_gaussian as lg

N = 80  # steps; 81 states of dimension 4 -> a 324-unknown batch problem


@pytest.fixture(scope="module")
def problem():
    # 2-D damped constant-velocity target with an acceleration input, dt = 0.1 s
    dt = 0.1
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, -0.2, 0.1], [0, 0, -0.1, -0.2]], dtype=float)
    F = expm(A * dt)
    B = np.vstack([0.5 * dt**2 * np.eye(2), dt * np.eye(2)])
    Q = np.diag([1e-4, 1e-4, 4e-2, 4e-2]) + 1e-5  # full, PD
    H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0.3, 1.0]])
    R = np.array([[4.0, 0.5, 0.0], [0.5, 2.0, 0.0], [0.0, 0.0, 0.25]])
    model = lg.LinearGaussianModel(F=F, Q=Q, H=H, R=R, x0=np.array([0, 0, 10, -3.0]), P0=np.diag([25, 25, 4, 4.0]), B=B)
    rng = np.random.default_rng(11)
    u = rng.normal(0, 1, size=(N + 1, 2))
    observed = np.ones((N + 1, 3), dtype=bool)
    observed[:, 0] = np.arange(N + 1) % 5 == 0  # multi-rate: x every 5th step
    observed[:, 1] = np.arange(N + 1) % 5 == 2  # y every 5th step, offset
    observed[30:45, 2] = False  # a gap in the fast channel
    x, z = lg.simulate(model, N, rng, u=u, observed=observed)
    return model, u, x, z


def test_two_filter_with_diffuse_backward_equals_rts_to_1e8(problem):
    model, u, _, z = problem
    x_rts, P_rts = lg.rts_smoother(model, z, u)
    x_tf, P_tf = lg.two_filter_smoother(model, z, u)
    np.testing.assert_allclose(x_tf, x_rts, rtol=0, atol=1e-8)
    np.testing.assert_allclose(P_tf, P_rts, rtol=0, atol=1e-8)


def test_rts_and_two_filter_equal_batch_least_squares(problem):
    model, u, _, z = problem
    x_ls, P_ls = lg.batch_least_squares(model, z, u)
    for x_s, P_s in (lg.rts_smoother(model, z, u), lg.two_filter_smoother(model, z, u)):
        np.testing.assert_allclose(x_s, x_ls, rtol=0, atol=1e-8)
        np.testing.assert_allclose(P_s, P_ls, rtol=0, atol=1e-8)


def test_literal_paper_form_adds_exactly_one_extra_copy_of_each_measurement(problem):
    # forward filtered + backward filtered counts z_k twice: its information exceeds the
    # smoother's by exactly H_k^T R_k^-1 H_k at a measured step, and equals it elsewhere
    model, u, _, z = problem
    _, P_s = lg.two_filter_smoother(model, z, u)
    _, P_lit = lg.two_filter_smoother(model, z, u, literal_paper=True)
    for k in range(N + 1):
        ok = ~np.isnan(z[k])
        H, R = model.H[ok], model.R[np.ix_(ok, ok)]
        extra = H.T @ np.linalg.solve(R, H) if ok.any() else np.zeros((4, 4))
        d_info = np.linalg.inv(P_lit[k]) - np.linalg.inv(P_s[k])
        np.testing.assert_allclose(d_info, extra, rtol=0, atol=1e-7 * max(1.0, np.abs(extra).max()))
    measured = ~np.isnan(z).all(axis=1)
    # so the literal covariance is strictly smaller where something was measured
    gap = np.linalg.eigvalsh(P_s[measured] - P_lit[measured])
    assert gap.min() > -1e-12 and (gap.max(axis=1) > 1e-6).all()


def test_covariance_form_backward_filter_equals_information_form_with_same_prior(problem):
    # the nonlinear smoother runs a covariance-form backward filter on the time-reversed
    # model from a large finite prior; on a linear model that must be the same numbers as
    # the information-form backward filter started from the same prior information
    model, u, _, z = problem
    x_end = np.array([5.0, -2.0, 8.0, 1.0])
    P_end = np.diag([1e4, 1e4, 1e2, 1e2])
    x_cov, P_cov = lg.two_filter_smoother(model, z, u, backward_prior=(x_end, P_end))
    _, _, xf, Pf = lg.kalman_filter(model, z, u)
    Y_end = np.linalg.inv(P_end)
    yp, Yp, _, _ = lg.backward_information_filter(model, z, u, Y_end=Y_end, y_end=Y_end @ x_end)
    x_inf, P_inf = lg.information_combine(xf, Pf, yp, Yp)
    # round-off of Kalman updates from a 1e4 prior: ~1e4 * eps relative, far below 1e-8
    np.testing.assert_allclose(x_cov, x_inf, rtol=0, atol=1e-8)
    np.testing.assert_allclose(P_cov, P_inf, rtol=0, atol=1e-8)


def test_large_finite_backward_prior_converges_to_exact_smoother(problem):
    # a backward prior of variance s adds information ~1/s at k = N; to first order the
    # smoothed mean moves by P_s (1/s) |x_s - x_end| (x10 margin for the propagation through F)
    model, u, _, z = problem
    x_rts, P_rts = lg.rts_smoother(model, z, u)
    x_end = np.zeros(4)
    bound = lambda s: 10.0 * P_rts.max() * np.abs(x_rts - x_end).max() / s  # noqa: E731
    x_big, _ = lg.two_filter_smoother(model, z, u, backward_prior=(x_end, 1e8 * np.eye(4)))
    x_small, _ = lg.two_filter_smoother(model, z, u, backward_prior=(x_end, 1.0 * np.eye(4)))
    assert np.abs(x_big - x_rts).max() < bound(1e8)
    assert np.abs(x_small - x_rts).max() > 1e-3  # not vacuous: a tight prior does move the estimate
