"""Sigma-point Kalman filter steps of the paper: forecast (eq. 10) and data assimilation (eq. 11).

Pure functions, arrays in and arrays out; the time loop lives in :mod:`estimation.filters`.

Sigma points
    The default is the cubature rule of Arasaratnam & Haykin (2009), as the paper
    sets "the UKF parameters as in (Arasaratnam and Haykin, 2009)": 2n points
    ``x +- sqrt(n) * S[:, i]`` (S S^T = P) with equal weights 1/(2n).  The scaled
    unscented transform (Julier & Uhlmann 2004; alpha, beta, kappa) is selectable
    with ``SigmaRule("unscented", ...)``; alpha=1, beta=0, kappa=0 gives the
    cubature points plus a zero-weight centre point.

Input noise Q1
    The input noise w1 enters the dynamics nonlinearly (``r = r_m - b_r - w_r``), so
    :func:`forecast` augments the state with w1: sigma points are drawn in 16 + 6
    dimensions from blockdiag(P, Q1), w1 is held constant over the step and passed
    to :func:`estimation.model.rk4_step`.  Q2 is added to the propagated covariance
    (additive form).  Both are used as given; the run loop scales them for partial
    steps (see :mod:`estimation.filters`).

Square roots and positive definiteness
    :func:`estimation.linalg.robust_sqrt` returns the lower Cholesky factor; if Cholesky fails it
    symmetrises, clips the eigenvalues to ``1e-12 * max(eig)`` (at least 1e-30) and
    returns ``V sqrt(w)``, a valid (non-triangular) square root.  Every covariance
    leaving a function here is symmetrised.  The innovation covariance is inverted
    through its Cholesky factor with the same fallback, so a step never produces NaN
    from a finite input.

Quaternion policy
    ``normalize=True`` (default) renormalises the quaternion of the weighted sigma
    point mean in :func:`forecast` and of the updated mean in
    :func:`data_assimilation`; the covariance is taken about the reported mean.
    A quaternion measurement and its prediction are sign-aligned (q and -q are the
    same attitude) before the innovation is formed, see :func:`data_assimilation`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from estimation import attitude, model
from estimation.linalg import robust_sqrt, solve_spd, symmetrize


@dataclass(frozen=True)
class SigmaRule:
    """Which sigma points: ``kind`` = "cubature" (default) or "unscented" (scaled UT)."""

    kind: str = "cubature"
    alpha: float = 1.0
    beta: float = 0.0
    kappa: float = 0.0

    def __post_init__(self):
        if self.kind not in ("cubature", "unscented"):
            raise ValueError(f"SigmaRule.kind must be 'cubature' or 'unscented', got {self.kind!r}")


CUBATURE = SigmaRule()


@lru_cache(maxsize=64)
def sigma_weights(rule: SigmaRule, n: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Mean weights wm, covariance weights wc and the square-root scale c for n dimensions.

    The points are ``x``, ``x + c S[:, i]``, ``x - c S[:, i]`` (unscented, 2n+1) or
    ``x + c S[:, i]``, ``x - c S[:, i]`` (cubature, 2n, c = sqrt(n)).
    """
    if rule.kind == "cubature":
        w = np.full(2 * n, 1.0 / (2 * n))
        w.setflags(write=False)
        return w, w, float(np.sqrt(n))
    lam = rule.alpha**2 * (n + rule.kappa) - n
    wm = np.full(2 * n + 1, 1.0 / (2.0 * (n + lam)))
    wc = wm.copy()
    wm[0] = lam / (n + lam)
    wc[0] = wm[0] + 1.0 - rule.alpha**2 + rule.beta
    wm.setflags(write=False)
    wc.setflags(write=False)
    return wm, wc, float(np.sqrt(n + lam))


def sigma_points_from_sqrt(x: np.ndarray, S: np.ndarray, rule: SigmaRule = CUBATURE):
    """Sigma points (npts, n) of mean x (n,) and square root S (n, n), with wm and wc."""
    n = x.shape[-1]
    wm, wc, c = sigma_weights(rule, n)
    cs = c * S.T  # rows are the scaled columns of S
    parts = [x + cs, x - cs]
    if rule.kind == "unscented":
        parts.insert(0, x[None, :])
    return np.concatenate(parts, axis=0), wm, wc


def sigma_points(x: np.ndarray, P: np.ndarray, rule: SigmaRule = CUBATURE):
    """Sigma points (npts, n) of N(x, P) and their mean and covariance weights."""
    return sigma_points_from_sqrt(np.asarray(x, dtype=float), robust_sqrt(P), rule)


def weighted_mean_cov(X: np.ndarray, wm: np.ndarray, wc: np.ndarray, normalize: bool):
    xm = wm @ X
    if normalize:
        attitude.normalize(xm, model.QUAT)
    D = X - xm
    return xm, D, (D.T * wc) @ D


def augmented_sigma_points(x: np.ndarray, P: np.ndarray, Q1: np.ndarray | None, rule: SigmaRule = CUBATURE):
    """Sigma points of N(x, P), augmented with the input noise N(0, Q1) when Q1 is given.

    Returns X (npts, n), W1 (npts, m) or None, and the mean/covariance weights: with Q1
    (m, m) not None and not all zero the points are drawn in n + m dimensions from
    blockdiag(P, Q1) (augmented state, eq. 10 with input noise).
    """
    S = robust_sqrt(P)
    n = x.shape[0]
    if Q1 is None or not np.any(Q1):
        X, wm, wc = sigma_points_from_sqrt(x, S, rule)
        return X, None, wm, wc
    m = Q1.shape[0]
    Sa = np.zeros((n + m, n + m))
    Sa[:n, :n] = S
    Sa[n:, n:] = robust_sqrt(Q1)
    Xa, wm, wc = sigma_points_from_sqrt(np.concatenate([x, np.zeros(m)]), Sa, rule)
    return Xa[:, :n], Xa[:, n:], wm, wc


def propagate(
    x: np.ndarray,
    P: np.ndarray,
    fx,
    Q1: np.ndarray | None,
    Q2: np.ndarray | None,
    rule: SigmaRule = CUBATURE,
    normalize: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Unscented propagation of N(x, P) through ``fx(X, W1)`` with input noise Q1 and additive Q2.

    ``fx`` maps all sigma points at once: X (npts, n) and W1 (npts, m) or None -> (npts, n).
    With Q1 (m, m) not None and not all zero, the sigma points are drawn in n + m dimensions
    from blockdiag(P, Q1) (augmented state); Q2 (n, n) is added to the covariance.
    ``normalize`` renormalises the quaternion block of the mean (16-state model only).
    """
    X, W1, wm, wc = augmented_sigma_points(x, P, Q1, rule)
    Xf = fx(X, W1)
    x_pred, _, P_pred = weighted_mean_cov(Xf, wm, wc, normalize)
    if Q2 is not None:
        P_pred = P_pred + Q2
    return x_pred, symmetrize(P_pred)


def forecast(
    x: np.ndarray,
    P: np.ndarray,
    u_start: np.ndarray,
    u_end: np.ndarray,
    dt: float,
    Q1: np.ndarray | None,
    Q2: np.ndarray | None,
    rule: SigmaRule = CUBATURE,
    normalize: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """State part of eq. (10): propagate N(x, P) over dt with input noise Q1 and additive Q2.

    ``u_start``/``u_end`` are the measured inputs at the two ends of the step (linear
    interpolation inside RK4); dt may be negative (backward filter, eq. 15).  Q1 (6, 6)
    is the covariance of the input error held over this step (None or all zero: no
    augmentation), Q2 (16, 16) the additive noise of this step.  All sigma points go
    through :func:`estimation.model.rk4_step` in one vectorised call.
    Returns the predicted mean (16,) and covariance (16, 16).
    """

    def fx(X, W1):
        return model.rk4_step(X, u_start, u_end, dt, w1=W1)

    return propagate(x, P, fx, Q1, Q2, rule, normalize)


def predict_measurements(x_pred: np.ndarray, P_pred: np.ndarray, hs, rule: SigmaRule = CUBATURE):
    """Measurement part of eq. (10): y_hat, P_yy (without R) and P_xy for the functions hs.

    ``hs`` is a sequence of vectorised measurement functions x (..., 16) -> (..., m_i);
    sigma points are redrawn from (x_pred, P_pred) (cubature Kalman filter, so that the
    added Q2 is reflected) and every h sees all of them at once.  The stacked
    prediction has dimension sum(m_i).
    """
    X, wm, wc = sigma_points(x_pred, P_pred, rule)
    Y = np.concatenate([h(X) for h in hs], axis=-1)
    y_hat = wm @ Y
    DY = Y - y_hat
    DX = X - wm @ X
    P_yy = (DY.T * wc) @ DY
    P_xy = (DX.T * wc) @ DY
    return y_hat, symmetrize(P_yy), P_xy


def data_assimilation(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    y_hat: np.ndarray,
    P_yy: np.ndarray,
    P_xy: np.ndarray,
    normalize: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (11): update with measurement y given the forecast; returns x, P and the innovation.

    ``P_yy`` must already include R.  Quaternion blocks of y must already be sign-aligned
    (:func:`estimation.attitude.align_blocks`).  Gain K = P_xy P_yy^-1 through a Cholesky solve,
    P = P_pred - K P_yy K^T, symmetrised.
    """
    nu = y - y_hat  # eq. (12), the innovation
    K = solve_spd(P_yy, P_xy.T).T
    x = x_pred + K @ nu
    if normalize:
        attitude.normalize(x, model.QUAT)
    P = symmetrize(P_pred - K @ P_yy @ K.T)
    return x, P, nu
