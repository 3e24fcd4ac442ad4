"""Consistency metrics: NEES, NIS with two-sided chi-square bounds, 0.99 position ellipses.

NEES on the 16-state model is taken in the 15-dimensional error chart: the
quaternion error is the small rotation dtheta = 2 vec(conj(e_hat) (x) e_true) (3
components) instead of the 4 quaternion differences, whose radial direction is
constrained (unit norm) and whose covariance is nearly singular there.  Its
covariance is T P T^T with T = blockdiag(I3, G(e_hat), I9), G the 3x4 matrix of
dtheta/de (:func:`estimation.attitude.error_chart`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from estimation import attitude, model
from estimation.linalg import symmetrize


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
    L = np.linalg.cholesky(symmetrize(P))
    z = np.linalg.solve(L, e[..., None])[..., 0]
    return np.sum(z * z, axis=-1)


def nees(x_true: np.ndarray, x_est: np.ndarray, P: np.ndarray, confidence: float = 0.99) -> ChiSquareTest:
    """Normalised estimation error squared per sample.

    For the 16-state model (last axis 16, or 18 with the wind) the error is taken in the (n-1)-D chart (see the
    module docstring); any other dimension is a plain vector error e^T P^-1 e.
    """
    x_true, x_est, P = np.asarray(x_true, float), np.asarray(x_est, float), np.asarray(P, float)
    if x_est.shape[-1] in model.STATE_SIZES:
        err, C = attitude.error_chart(x_true, x_est, P, model.QUAT)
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
    w, V = np.linalg.eigh(symmetrize(P_pos))
    k = chi2.ppf(confidence, 2)
    half_axes = np.sqrt(k * np.maximum(w[..., ::-1], 0.0))
    major = V[..., :, 1]
    angle = np.arctan2(major[..., 1], major[..., 0])
    return half_axes, angle
