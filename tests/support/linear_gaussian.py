"""Linear-Gaussian test bed for the smoothers: exact references in closed form.

Model: ``x_{k+1} = F x_k + B u_k + w_k``, ``w_k ~ N(0, Q)``; ``z_k = H x_k + v_k``,
``v_k ~ N(0, R)``, k = 0..N; prior ``x_0 ~ N(x0, P0)``.  Measurements are given as
an (N+1, m) array with NaN where a component was not measured (multi-rate).

On this problem the Kalman filter + RTS smoother, the two-filter smoother with a
diffuse backward information filter, and batch weighted least squares over the
whole trajectory are the same estimator; the tests hold the nonlinear code's
combination functions against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimation.two_filter import information_combine, two_filter_combine

__all__ = [
    "LinearGaussianModel",
    "simulate",
    "kalman_filter",
    "rts_smoother",
    "backward_information_filter",
    "backward_kalman_filter",
    "two_filter_smoother",
    "batch_least_squares",
]


@dataclass(frozen=True)
class LinearGaussianModel:
    F: np.ndarray  # (n, n)
    Q: np.ndarray  # (n, n)
    H: np.ndarray  # (m, n)
    R: np.ndarray  # (m, m), diagonal blocks of missing components are dropped
    x0: np.ndarray  # (n,)
    P0: np.ndarray  # (n, n)
    B: np.ndarray | None = None  # (n, p)

    def drift(self, u: np.ndarray | None, k: int) -> np.ndarray:
        return np.zeros(self.F.shape[0]) if (u is None or self.B is None) else self.B @ u[k]


def simulate(model: LinearGaussianModel, N: int, rng: np.random.Generator, u=None, observed=None):
    """Truth x (N+1, n) and measurements z (N+1, m), NaN where ``observed`` (N+1, m) is False."""
    n, m = model.F.shape[0], model.H.shape[0]
    x = np.empty((N + 1, n))
    x[0] = rng.multivariate_normal(model.x0, model.P0)
    for k in range(N):
        x[k + 1] = model.F @ x[k] + model.drift(u, k) + rng.multivariate_normal(np.zeros(n), model.Q)
    z = x @ model.H.T + rng.multivariate_normal(np.zeros(m), model.R, size=N + 1)
    if observed is not None:
        z = np.where(observed, z, np.nan)
    return x, z


def _measurement(model, z_k):
    """H, R, z of the components present at one step (possibly empty)."""
    ok = ~np.isnan(z_k)
    return model.H[ok], model.R[np.ix_(ok, ok)], z_k[ok]


def _kalman_update(x, P, H, R, zk):
    """Kalman measurement update in Joseph form; no measurement (zk empty): unchanged."""
    if not zk.size:
        return x, P
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T
    I_KH = np.eye(x.size) - K @ H
    return x + K @ (zk - H @ x), I_KH @ P @ I_KH.T + K @ R @ K.T


def kalman_filter(model: LinearGaussianModel, z: np.ndarray, u=None):
    """Forward KF.  Returns (x_pred, P_pred, x_filt, P_filt), each over k = 0..N (pred_0 = prior)."""
    N1, n = z.shape[0], model.F.shape[0]
    xp, Pp, xf, Pf = np.empty((N1, n)), np.empty((N1, n, n)), np.empty((N1, n)), np.empty((N1, n, n))
    x, P = model.x0.astype(float), model.P0.astype(float)
    for k in range(N1):
        if k > 0:
            x = model.F @ x + model.drift(u, k - 1)
            P = model.F @ P @ model.F.T + model.Q
        xp[k], Pp[k] = x, P
        x, P = _kalman_update(x, P, *_measurement(model, z[k]))
        xf[k], Pf[k] = x, P
    return xp, Pp, xf, Pf


def rts_smoother(model: LinearGaussianModel, z: np.ndarray, u=None):
    """Rauch-Tung-Striebel smoother over the forward KF.  Returns (x_s, P_s) over k = 0..N."""
    xp, Pp, xf, Pf = kalman_filter(model, z, u)
    xs, Ps = xf.copy(), Pf.copy()
    for k in range(z.shape[0] - 2, -1, -1):
        G = np.linalg.solve(Pp[k + 1], model.F @ Pf[k]).T  # G = P_f F^T P_pred^-1
        xs[k] = xf[k] + G @ (xs[k + 1] - xp[k + 1])
        Ps[k] = Pf[k] + G @ (Ps[k + 1] - Pp[k + 1]) @ G.T
    return xs, Ps


def backward_information_filter(model: LinearGaussianModel, z: np.ndarray, u=None, Y_end=None, y_end=None):
    """Backward information filter from a diffuse prior (``Y_end = 0``) at k = N.

    Returns (y_pred, Y_pred, y_filt, Y_filt) over k = 0..N: *predicted* = information
    about x_k from z_{k+1..N}, *filtered* = from z_{k..N}.  Prediction from k+1 to k
    through ``x_{k+1} = F x_k + B u_k + w_k`` (no inverse of F or Y needed):
    ``Y_k = F^T (I + Y_{k+1} Q)^-1 Y_{k+1} F``, ``y_k = F^T (I + Y_{k+1} Q)^-1 (y_{k+1} - Y_{k+1} B u_k)``.
    """
    N1, n = z.shape[0], model.F.shape[0]
    yp, Yp, yf, Yf = np.empty((N1, n)), np.empty((N1, n, n)), np.empty((N1, n)), np.empty((N1, n, n))
    Y = np.zeros((n, n)) if Y_end is None else np.array(Y_end, dtype=float)
    y = np.zeros(n) if y_end is None else np.array(y_end, dtype=float)
    for k in range(N1 - 1, -1, -1):
        if k < N1 - 1:
            A = np.linalg.solve(np.eye(n) + Y @ model.Q, np.column_stack([Y @ model.F, y - Y @ model.drift(u, k)]))
            Y = model.F.T @ A[:, :n]
            Y = 0.5 * (Y + Y.T)
            y = model.F.T @ A[:, n]
        yp[k], Yp[k] = y, Y
        H, R, zk = _measurement(model, z[k])
        if zk.size:
            Y = Y + H.T @ np.linalg.solve(R, H)
            y = y + H.T @ np.linalg.solve(R, zk)
        yf[k], Yf[k] = y, Y
    return yp, Yp, yf, Yf


def backward_kalman_filter(model: LinearGaussianModel, z: np.ndarray, x_end, P_end, u=None):
    """Covariance-form Kalman filter on the time-reversed model (eq. 15-16), from x_end, P_end at k = N.

    ``x_k = F^-1 (x_{k+1} - B u_k - w_k)``: ``x^-_k = F^-1 (x_{k+1} - B u_k)``,
    ``P^-_k = F^-1 (P_{k+1} + Q) F^-T``.  This is what the nonlinear backward UKF does
    (with a large but finite prior).  Returns (x_pred, P_pred, x_filt, P_filt) over k = 0..N.
    """
    N1, n = z.shape[0], model.F.shape[0]
    Finv = np.linalg.inv(model.F)
    xp, Pp, xf, Pf = np.empty((N1, n)), np.empty((N1, n, n)), np.empty((N1, n)), np.empty((N1, n, n))
    x, P = np.array(x_end, dtype=float), np.array(P_end, dtype=float)
    for k in range(N1 - 1, -1, -1):
        if k < N1 - 1:
            x = Finv @ (x - model.drift(u, k))
            P = Finv @ (P + model.Q) @ Finv.T
        xp[k], Pp[k] = x, P
        x, P = _kalman_update(x, P, *_measurement(model, z[k]))
        xf[k], Pf[k] = x, P
    return xp, Pp, xf, Pf


def two_filter_smoother(model: LinearGaussianModel, z: np.ndarray, u=None, literal_paper: bool = False,
                        backward_prior=None):
    """Two-filter smoother, eq. (17)-(18).  Returns (x_s, P_s) over k = 0..N.

    Default: forward filtered with backward *predicted* (Fraser-Potter, each z_k once).
    ``literal_paper=True``: forward filtered with backward filtered (z_k twice).
    ``backward_prior=None``: diffuse backward information filter (exact smoother).
    ``backward_prior=(x_end, P_end)``: covariance-form backward KF started there, as the
    nonlinear backward UKF is, fused by :func:`two_filter_combine`.
    """
    _, _, xf, Pf = kalman_filter(model, z, u)
    if backward_prior is None:
        yp, Yp, yb, Yb = backward_information_filter(model, z, u)
        if literal_paper:
            yp, Yp = yb, Yb
        return information_combine(xf, Pf, yp, Yp)
    xbp, Pbp, xbf, Pbf = backward_kalman_filter(model, z, *backward_prior, u=u)
    if literal_paper:
        xbp, Pbp = xbf, Pbf
    return two_filter_combine(xf, Pf, xbp, Pbp)


def batch_least_squares(model: LinearGaussianModel, z: np.ndarray, u=None):
    """MAP of the whole trajectory by weighted least squares on its (N+1) n unknowns.

    Minimises the prior, process and measurement residuals weighted by P0^-1, Q^-1,
    R^-1; the posterior covariance is the inverse of the normal matrix, its diagonal
    blocks are the smoothed covariances.  Returns (x_s (N+1, n), P_s (N+1, n, n)).
    """
    N1, n = z.shape[0], model.F.shape[0]
    A = np.zeros((N1 * n, N1 * n))
    b = np.zeros(N1 * n)
    P0i, Qi = np.linalg.inv(model.P0), np.linalg.inv(model.Q)
    A[:n, :n] += P0i
    b[:n] += P0i @ model.x0
    for k in range(N1 - 1):  # residual x_{k+1} - F x_k - B u_k, Jacobian [-F, I]
        J = np.hstack([-model.F, np.eye(n)])
        s = slice(k * n, (k + 2) * n)
        A[s, s] += J.T @ Qi @ J
        b[s] += J.T @ Qi @ model.drift(u, k)
    for k in range(N1):
        H, R, zk = _measurement(model, z[k])
        if zk.size:
            s = slice(k * n, (k + 1) * n)
            Ri = np.linalg.inv(R)
            A[s, s] += H.T @ Ri @ H
            b[s] += H.T @ Ri @ zk
    cov = np.linalg.inv(A)
    x = (cov @ b).reshape(N1, n)
    P = np.stack([cov[k * n : (k + 1) * n, k * n : (k + 1) * n] for k in range(N1)])
    return x, P
