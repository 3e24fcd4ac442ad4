"""Consistency metrics: NEES, NIS with two-sided chi-square bounds, 0.99 position ellipses.

NEES on the 16-state model is taken in the 15-dimensional error chart: the
quaternion error is the small rotation dtheta = 2 vec(conj(e_hat) (x) e_true) (3
components) instead of the 4 quaternion differences, whose radial direction is
constrained (unit norm) and whose covariance is nearly singular there.  Its
covariance is T P T^T with T = blockdiag(I3, 2 M(e_hat), I9), M the 3x4 matrix of
dtheta/de.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from estimation import model


@dataclass(frozen=True)
class ChiSquareTest:
    """Per-sample statistic ``values (K,)`` of ``dof`` degrees of freedom and its two-sided band."""

    values: np.ndarray
    dof: int
    lower: float
    upper: float

    @property
    def inside(self) -> np.ndarray:
        return (self.values >= self.lower) & (self.values <= self.upper)

    @property
    def fraction_inside(self) -> float:
        return float(np.mean(self.inside)) if self.values.size else float("nan")


def chi2_band(dof: int, confidence: float = 0.99) -> tuple[float, float]:
    """Two-sided chi-square bounds holding ``confidence`` of the mass."""
    a = 0.5 * (1.0 - confidence)
    return float(chi2.ppf(a, dof)), float(chi2.ppf(1.0 - a, dof))


def _quadratic(e: np.ndarray, P: np.ndarray) -> np.ndarray:
    L = np.linalg.cholesky(0.5 * (P + np.swapaxes(P, -1, -2)))
    z = np.linalg.solve(L, e[..., None])[..., 0]
    return np.sum(z * z, axis=-1)


def attitude_jacobian(e_hat: np.ndarray) -> np.ndarray:
    """M (..., 3, 4) with dtheta = 2 M(e_hat) e for e near e_hat."""
    q0, q1, q2, q3 = np.moveaxis(np.asarray(e_hat, dtype=float), -1, 0)
    M = np.empty(np.shape(q0) + (3, 4))
    M[..., 0, :] = np.stack([-q1, q0, q3, -q2], axis=-1)
    M[..., 1, :] = np.stack([-q2, -q3, q0, q1], axis=-1)
    M[..., 2, :] = np.stack([-q3, q2, -q1, q0], axis=-1)
    return M


def error_chart(x_true: np.ndarray, x_est: np.ndarray, P: np.ndarray):
    """(n-1)-D errors and covariances of the n-state model (15-D for 16 states, 17-D with the wind)."""
    x_true = np.asarray(x_true, dtype=float)
    x_est = np.asarray(x_est, dtype=float)
    e_true = x_true[..., model.QUAT] * np.where(
        np.sum(x_true[..., model.QUAT] * x_est[..., model.QUAT], axis=-1, keepdims=True) < 0, -1.0, 1.0
    )
    M = attitude_jacobian(x_est[..., model.QUAT])
    dtheta = 2.0 * np.einsum("...ij,...j->...i", M, e_true)
    err = np.concatenate([x_true[..., 0:3] - x_est[..., 0:3], dtheta, x_true[..., 7:] - x_est[..., 7:]], axis=-1)
    n = np.shape(x_est)[-1]
    T = np.zeros(np.shape(x_est)[:-1] + (n - 1, n))
    T[..., 0:3, 0:3] = np.eye(3)
    T[..., 3:6, 3:7] = 2.0 * M
    T[..., 6:, 7:] = np.eye(n - 7)
    return err, T @ P @ np.swapaxes(T, -1, -2)


def nees(x_true: np.ndarray, x_est: np.ndarray, P: np.ndarray, confidence: float = 0.99) -> ChiSquareTest:
    """Normalised estimation error squared per sample.

    For the 16-state model (last axis 16, or 18 with the wind) the error is taken in the (n-1)-D chart (see the
    module docstring); any other dimension is a plain vector error e^T P^-1 e.
    """
    x_true, x_est, P = np.asarray(x_true, float), np.asarray(x_est, float), np.asarray(P, float)
    if x_est.shape[-1] in model.STATE_SIZES:
        err, C = error_chart(x_true, x_est, P)
    else:
        err, C = x_true - x_est, P
    dof = err.shape[-1]
    return ChiSquareTest(np.atleast_1d(_quadratic(err, C)), dof, *chi2_band(dof, confidence))


def nis(nu: np.ndarray, S: np.ndarray, confidence: float = 0.99) -> ChiSquareTest:
    """Normalised innovation squared nu^T S^-1 nu per sample (nu (K, m), S (K, m, m))."""
    nu, S = np.asarray(nu, float), np.asarray(S, float)
    dof = nu.shape[-1]
    return ChiSquareTest(np.atleast_1d(_quadratic(nu, S)), dof, *chi2_band(dof, confidence))


def confidence_ellipse(P_pos: np.ndarray, confidence: float = 0.99):
    """Half axes (..., 2) [major, minor] and angle (...) [rad, from north towards east] of the
    horizontal-position confidence ellipse of covariance P_pos (..., 2, 2) (north, east):
    half axes sqrt(chi2.ppf(confidence, 2) * eig)."""
    P_pos = np.asarray(P_pos, dtype=float)
    w, V = np.linalg.eigh(0.5 * (P_pos + np.swapaxes(P_pos, -1, -2)))
    k = chi2.ppf(confidence, 2)
    half_axes = np.sqrt(k * np.maximum(w[..., ::-1], 0.0))
    major = V[..., :, 1]
    angle = np.arctan2(major[..., 1], major[..., 0])
    return half_axes, angle
