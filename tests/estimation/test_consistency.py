"""Guards of the consistency metrics (estimation/consistency.py): chi-square bands, NEES chart, ellipses."""

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import binom, chi2

from estimation import attitude, consistency, model


def test_nis_of_true_gaussian_samples_fills_the_99_percent_band():
    rng = np.random.default_rng(0)
    n = 4000
    A = rng.normal(size=(3, 3))
    S = A @ A.T + np.eye(3)
    nu = rng.multivariate_normal(np.zeros(3), S, n)
    test = consistency.nis(nu, np.broadcast_to(S, (n, 3, 3)))
    np.testing.assert_allclose([test.lower, test.upper], chi2.ppf([0.005, 0.995], 3), rtol=1e-12)
    # the count inside is Binomial(n, 0.99): accept its central 99.9 %
    lo, hi = binom.ppf([0.0005, 0.9995], n, 0.99) / n
    assert lo <= test.fraction_inside <= hi


def test_nees_chart_of_16_state_model_is_chi2_15_for_tangent_errors():
    rng = np.random.default_rng(1)
    n = 3000
    x_est = np.zeros((n, 16))
    x_est[:, model.QUAT] = Rotation.random(n, random_state=rng).as_quat(scalar_first=True)
    x_est[:, 7:10] = rng.normal(0, 50, (n, 3))
    sig = np.r_[np.full(3, 0.5), np.full(3, 0.02), np.full(3, 2.0), np.full(6, 0.01)]  # vel, dtheta, pos, biases
    err = rng.normal(size=(n, 15)) * sig
    x_true = x_est.copy()
    x_true[:, 0:3] += err[:, 0:3]
    dq = Rotation.from_rotvec(err[:, 3:6])  # body-frame attitude error: e_true = e_hat (x) dq
    x_true[:, model.QUAT] = (Rotation.from_quat(x_est[:, model.QUAT], scalar_first=True) * dq).as_quat(
        scalar_first=True
    )
    x_true[:, model.QUAT] *= -1.0  # the sign of the quaternion must not matter
    x_true[:, 7:] += err[:, 6:]
    # the covariance of the 4 quaternion components for a tangent error: (1/4) M^T Sigma M (+ tiny radial)
    M = 0.5 * attitude.tangent(x_est[:, model.QUAT])  # d theta = 2 M de
    P = np.zeros((n, 16, 16))
    idx = np.r_[0:3, 7:16]
    P[:, idx, idx] = np.r_[sig[0:3], sig[6:]] ** 2
    P[:, 3:7, 3:7] = 0.25 * np.swapaxes(M, 1, 2) @ (np.eye(3) * sig[3] ** 2) @ M
    P[:, 3:7, 3:7] += 1e-12 * np.einsum("ni,nj->nij", x_est[:, model.QUAT], x_est[:, model.QUAT])
    test = consistency.nees(x_true, x_est, P)
    assert test.dof == 15
    # sample mean of chi2(15): sd sqrt(30 / n); the small-angle chart error (theta^2 / 24 ~ 2e-5) is negligible
    assert abs(np.mean(test.values) - 15.0) < 4 * np.sqrt(30 / n)
    lo, hi = binom.ppf([0.0005, 0.9995], n, 0.99) / n
    assert lo <= test.fraction_inside <= hi


def test_confidence_ellipse_half_axes_angle_and_coverage():
    k = chi2.ppf(0.99, 2)
    axes, angle = consistency.confidence_ellipse(np.diag([4.0, 1.0]))
    np.testing.assert_allclose(axes, [np.sqrt(4 * k), np.sqrt(k)])
    assert np.isclose(np.abs(np.cos(angle)), 1.0)  # major axis along north
    th = np.radians(30.0)
    Rm = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    P = Rm @ np.diag([9.0, 1.0]) @ Rm.T
    axes, angle = consistency.confidence_ellipse(P)
    assert np.isclose(np.tan(angle), np.tan(th))
    rng = np.random.default_rng(2)
    n = 20000
    pts = rng.multivariate_normal([0, 0], P, n)
    local = pts @ np.array([[np.cos(angle), np.sin(angle)], [-np.sin(angle), np.cos(angle)]]).T
    inside = (local[:, 0] / axes[0]) ** 2 + (local[:, 1] / axes[1]) ** 2 <= 1.0
    lo, hi = binom.ppf([0.0005, 0.9995], n, 0.99) / n
    assert lo <= inside.mean() <= hi
