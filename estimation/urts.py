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
values can overwrite P_k in place.

Quaternion: x^s_{k+1} is sign-aligned to x^-_{k+1} before the difference is formed,
and the smoothed quaternion is renormalised.  The difference is taken in the 16
components: all estimates involved are within the forward filter's attitude spread
of each other, and P^- keeps its additive Q2 on all four quaternion components, so
it is invertible.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from estimation import model
from estimation.ukf import CUBATURE, SigmaRule, robust_sqrt, sigma_points_from_sqrt, symmetrize

__all__ = ["forecast_with_cross", "urts_pass"]


def forecast_with_cross(x, P, u_start, u_end, dt, Q1, Q2, rule: SigmaRule = CUBATURE, normalize: bool = True):
    """:func:`estimation.ukf.forecast` that also returns C = cov(x_k, x_{k+1}) (16, 16).

    Same sigma points (augmented with Q1 when given), same RK4, same mean/covariance;
    ``tests/test_smoother_ukf.py`` holds it equal to ``forecast``.
    """
    n = x.shape[0]
    S = robust_sqrt(P)
    if Q1 is not None and np.any(Q1):
        m = Q1.shape[0]
        Sa = np.zeros((n + m, n + m))
        Sa[:n, :n] = S
        Sa[n:, n:] = robust_sqrt(Q1)
        Xa, wm, wc = sigma_points_from_sqrt(np.concatenate([x, np.zeros(m)]), Sa, rule)
        X = Xa[:, :n]
        Xf = model.rk4_step(X, u_start, u_end, dt, w1=Xa[:, n:])
    else:
        X, wm, wc = sigma_points_from_sqrt(x, S, rule)
        Xf = model.rk4_step(X, u_start, u_end, dt)
    x_pred = wm @ Xf
    if normalize:
        x_pred[model.QUAT] /= np.linalg.norm(x_pred[model.QUAT])
    D = Xf - x_pred
    P_pred = (D.T * wc) @ D
    if Q2 is not None:
        P_pred = P_pred + Q2
    C = ((X - x).T * wc) @ D
    return x_pred, symmetrize(P_pred), C


def urts_pass(x_f, P_f, steps, rule: SigmaRule = CUBATURE, normalize: bool = True, out_x=None, out_P=None):
    """Backward RTS recursion over forward filtered (x_f (K, 16), P_f (K, 16, 16)).

    ``steps(k)`` returns ``(u_start, u_end, dt, Q1, Q2)`` of the forward step from grid
    point k to k+1.  ``out_x``/``out_P`` receive the smoothed estimates (they may be
    ``x_f``/``P_f`` themselves: the pass reads row k before writing it).  Returns them.
    """
    K = x_f.shape[0]
    out_x = np.empty_like(x_f) if out_x is None else out_x
    out_P = np.empty_like(P_f) if out_P is None else out_P
    xs, Ps = x_f[K - 1].copy(), P_f[K - 1].copy()
    out_x[K - 1], out_P[K - 1] = xs, Ps
    q = model.QUAT
    for k in range(K - 2, -1, -1):
        xk, Pk = x_f[k].copy(), P_f[k].copy()
        u0, u1, dt, Q1, Q2 = steps(k)
        x_pred, P_pred, C = forecast_with_cross(xk, Pk, u0, u1, dt, Q1, Q2, rule, normalize)
        try:
            D = scipy.linalg.cho_solve(scipy.linalg.cho_factor(P_pred), C.T, check_finite=False).T
        except np.linalg.LinAlgError:
            D = np.linalg.lstsq(P_pred, C.T, rcond=1e-12)[0].T
        if float(xs[q] @ x_pred[q]) < 0.0:
            xs[q] = -xs[q]
        xs = xk + D @ (xs - x_pred)
        if normalize:
            xs[q] /= np.linalg.norm(xs[q])
        Ps = symmetrize(Pk + D @ (Ps - P_pred) @ D.T)
        out_x[k], out_P[k] = xs, Ps
    return out_x, out_P
