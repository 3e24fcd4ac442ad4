"""Unscented Rauch-Tung-Striebel smoother (Särkkä 2008) over a forward filter's grid.

Särkkä, "Unscented Rauch-Tung-Striebel smoother", IEEE TAC 53(3), 2008.  Given the
forward filtered estimates (x_k, P_k) at every grid point, the backward recursion is

    x^-_{k+1}, P^-_{k+1}, C_{k+1} = UT of f over [t_k, t_{k+1}] from N(x_k, P_k)   (eq. 10 again)
    D_k   = C_{k+1} (P^-_{k+1})^-1                      C = cov(x_k, x_{k+1})
    x^s_k = x_k + D_k (x^s_{k+1} - x^-_{k+1})
    P^s_k = P_k + D_k (P^s_{k+1} - P^-_{k+1}) D_k^T

The forecast is *recomputed* in the backward pass (same sigma rule, same augmented
input noise Q1, same partial-step noise as the forward run), so the forward pass
only has to keep x_k, P_k: 2.2 kB per grid point in float64, and the smoothed
values can overwrite P_k in place.  The forecasts depend only on the forward
estimates, so they are computed a block of steps at a time in one vectorised call
(:func:`forecast_with_cross_batch`); only the matrix recursion is sequential.

Quaternion: x^s_{k+1} is sign-aligned to x^-_{k+1} before the difference is formed,
and the smoothed quaternion is renormalised.  The difference is taken in the 16
components: all estimates involved are within the forward filter's attitude spread
of each other, and P^- keeps its additive Q2 on all four quaternion components, so
it is invertible.
"""

from __future__ import annotations

import numpy as np

from estimation import attitude, model, velocity_error
from estimation.linalg import robust_sqrt, symmetrize
from estimation.ukf import CUBATURE, SigmaRule, augmented_sigma_points, sigma_weights, weighted_mean_cov

__all__ = ["forecast_with_cross", "forecast_with_cross_batch", "urts_pass"]


def forecast_with_cross(x, P, u_start, u_end, dt, Q1, Q2, rule: SigmaRule = CUBATURE, normalize: bool = True):
    """:func:`estimation.ukf.forecast` that also returns C = cov(x_k, x_{k+1}) (16, 16).

    Same sigma points (augmented with Q1 when given), same RK4, same mean/covariance;
    ``tests/test_smoother_ukf.py`` holds it equal to ``forecast``.
    """
    X, W1, wm, wc = augmented_sigma_points(x, P, Q1, rule)
    Xf = model.rk4_step(X, u_start, u_end, dt, w1=W1)
    x_pred, D, P_pred = weighted_mean_cov(Xf, wm, wc, normalize)
    if Q2 is not None:
        P_pred = P_pred + Q2
    C = ((X - x).T * wc) @ D
    return x_pred, symmetrize(P_pred), C


def forecast_with_cross_batch(x, P, u0, u1, dt, q1_scale, q2_scale, Q1, Q2, rule: SigmaRule = CUBATURE,
                              normalize: bool = True, verr=None):
    """:func:`forecast_with_cross` for B independent steps at once (the RTS pass's forecasts).

    x (B, 16), P (B, 16, 16), u0/u1 (B, 6), dt/q1_scale/q2_scale (B,): step b propagates
    N(x_b, P_b) with input noise ``q1_scale_b Q1`` and additive ``q2_scale_b Q2`` (Q1 None: no
    input noise).  All B x npts sigma points go through one RK4 call; with ``verr``
    (:class:`estimation.velocity_error.VelocityError`, 21 states) each step's velocity-error map follows, as in
    the filters: x_pred <- F x_pred, P_pred <- F P_pred F^T + Q_d, C <- C F^T.  Returns
    x_pred (B, n), P_pred (B, n, n), C (B, n, n).
    """
    B, n = x.shape
    try:
        S = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        S = np.stack([robust_sqrt(Pb) for Pb in P])
    dt3 = np.asarray(dt, dtype=float)[:, None, None]
    if Q1 is not None and np.any(Q1):
        m = Q1.shape[0]
        wm, wc, c = sigma_weights(rule, n + m)
        cs = np.zeros((B, n + m, n + m))  # rows: scaled columns of blockdiag(S, sqrt(q1_scale Q1))
        cs[:, :n, :n] = c * np.swapaxes(S, 1, 2)
        cs[:, n:, n:] = c * np.sqrt(np.asarray(q1_scale, dtype=float))[:, None, None] * robust_sqrt(Q1).T
        xa = np.concatenate([x, np.zeros((B, m))], axis=1)[:, None, :]
        parts = [xa + cs, xa - cs]
        if rule.kind == "unscented":
            parts.insert(0, xa)
        Xa = np.concatenate(parts, axis=1)
        X = Xa[..., :n]
        Xf = model.rk4_step(X, u0[:, None, :], u1[:, None, :], dt3, w1=Xa[..., n:])
    else:
        wm, wc, c = sigma_weights(rule, n)
        cs = c * np.swapaxes(S, 1, 2)
        parts = [x[:, None, :] + cs, x[:, None, :] - cs]
        if rule.kind == "unscented":
            parts.insert(0, x[:, None, :])
        X = np.concatenate(parts, axis=1)
        Xf = model.rk4_step(X, u0[:, None, :], u1[:, None, :], dt3)
    x_pred = wm @ Xf
    if normalize:
        attitude.normalize(x_pred, model.QUAT)
    D = Xf - x_pred[:, None, :]
    Dw = np.swapaxes(D * wc[:, None], 1, 2)  # (B, n, npts), weighted deviations
    P_pred = Dw @ D
    if Q2 is not None:
        P_pred = P_pred + np.asarray(q2_scale, dtype=float)[:, None, None] * Q2
    C = np.swapaxes((X - x[:, None, :]) * wc[:, None], 1, 2) @ D
    if verr is not None:
        for b in range(B):  # the filters' exact linear step after the forecast (estimation.velocity_error)
            velocity_error.propagate_inplace(x_pred[b], P_pred[b], float(dt[b]), float(verr.tau), verr.variance)
            velocity_error.transition_columns(C[b], float(dt[b]), verr)
    return x_pred, symmetrize(P_pred), C


def urts_pass(x_f, P_f, u0, u1, dt, q1_scale, q2_scale, Q1, Q2, rule: SigmaRule = CUBATURE,
              normalize: bool = True, out_x=None, out_P=None, block: int = 256, verr=None):
    """Backward RTS recursion over forward filtered (x_f (K, 16), P_f (K, 16, 16)).

    The forward step k -> k+1 had inputs ``u0[k]``, ``u1[k]`` (K-1, 6), ``dt[k]`` and noise
    scales ``q1_scale[k]``, ``q2_scale[k]`` (K-1,) of Q1 and Q2 (as :mod:`estimation.filters`).
    The forecasts depend only on the forward estimates, so they are recomputed ``block``
    steps at a time in one vectorised call; only the cheap recursion is sequential.
    ``out_x``/``out_P`` receive the smoothed estimates (they may be ``x_f``/``P_f``: a block
    is read before it is written).  ``verr``: the velocity-error states' model (21 states), or None.
    Returns them.
    """
    K = x_f.shape[0]
    out_x = np.empty_like(x_f) if out_x is None else out_x
    out_P = np.empty_like(P_f) if out_P is None else out_P
    xs, Ps = x_f[K - 1].copy(), P_f[K - 1].copy()
    out_x[K - 1], out_P[K - 1] = xs, Ps
    q = model.QUAT
    hi = K - 1  # steps k in [lo, hi) still to smooth
    while hi > 0:
        lo = max(0, hi - block)
        xk, Pk = x_f[lo:hi].copy(), P_f[lo:hi].copy()
        x_pred, P_pred, C = forecast_with_cross_batch(xk, Pk, u0[lo:hi], u1[lo:hi], dt[lo:hi], q1_scale[lo:hi],
                                                      q2_scale[lo:hi], Q1, Q2, rule, normalize, verr)
        try:  # smoother gains D_k = C_{k+1} (P^-_{k+1})^-1, all of the block at once
            D = np.swapaxes(np.linalg.solve(P_pred, np.swapaxes(C, 1, 2)), 1, 2)
        except np.linalg.LinAlgError:
            D = np.stack([np.linalg.lstsq(Pp, Cb.T, rcond=1e-12)[0].T for Pp, Cb in zip(P_pred, C, strict=True)])
        for i in range(hi - lo - 1, -1, -1):
            if xs[q] @ x_pred[i, q] < 0.0:  # attitude.align for one sample, in place (per-sample loop)
                xs[q] *= -1.0
            xs = xk[i] + D[i] @ (xs - x_pred[i])
            if normalize:
                attitude.normalize(xs, q)
            Ps = Pk[i] + D[i] @ (Ps - P_pred[i]) @ D[i].T
            Ps = symmetrize(Ps)
            out_x[lo + i], out_P[lo + i] = xs, Ps
        hi = lo
    return out_x, out_P
