"""The attitude quaternion's algebra, written once: unit norm, sign alignment, the error chart and its
tangent maps.  Used by the UKF steps, the IMM mixing, the two-filter fusion, the RTS pass and NEES.

Conventions (docs/estimation.md): quaternions scalar first, body -> NED; a state vector holds its
quaternion in a block ``quat`` (``estimation.model.QUAT``), passed in by the caller so that this module
depends on numpy and scipy only (``estimation.model`` uses it).  Perturbations are on the right, in the
body frame: q = q_ref (x) Exp(theta), theta a rotation vector.

- q and -q are the same attitude: before any weighted average or difference a quaternion is flipped into
  the hemisphere of its reference (:func:`align`, :func:`align_blocks`, :func:`align_rows`).
- A weighted mean of unit quaternions is not unit: :func:`unit` / :func:`normalize` rescale it.
- The error chart: theta = 2 vec(q_ref^* (x) q) ~ G(q_ref) q near q_ref (:func:`tangent`), with the right
  inverse Xi(q)/2 (:func:`tangent_inverse`, G Xi/2 = I); :func:`error_state_map` is the (n-1) x n map of a
  whole state (identity elsewhere), :func:`error_chart` the NEES chart of an estimate against the truth.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "unit",
    "normalize",
    "align",
    "align_blocks",
    "align_rows",
    "skew",
    "tangent",
    "tangent_inverse",
    "right_jacobian",
    "error_state_map",
    "error_covariance",
    "error_chart",
]


def unit(q: np.ndarray) -> np.ndarray:
    """q (..., 4) scaled to unit norm (a new array)."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        return q / np.sqrt(q @ q)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def normalize(x: np.ndarray, quat: slice) -> np.ndarray:
    """Rescale the quaternion block ``quat`` of the states x (..., n) to unit norm, in place; returns x."""
    x[..., quat] = unit(x[..., quat])
    return x


def align(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """q (..., 4) with each quaternion flipped into the hemisphere of ref (..., 4) (broadcast; a new array)."""
    q = np.asarray(q, dtype=float)
    return np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0.0, -q, q)


def align_blocks(y: np.ndarray, ref: np.ndarray, quat_slices) -> np.ndarray:
    """Copy of the vector y with each of its quaternion blocks (slices) flipped to the hemisphere of ref's."""
    y = np.array(y, dtype=float, copy=True)
    for sl in quat_slices:
        if float(y[sl] @ ref[sl]) < 0.0:
            y[sl] = -y[sl]
    return y


def align_rows(xs: np.ndarray, ref: np.ndarray, quat: slice) -> np.ndarray:
    """States xs (r, n) with each quaternion block flipped into the hemisphere of ref (4,) (a copy if any flips)."""
    flip = xs[:, quat] @ ref < 0.0
    if not flip.any():
        return xs
    xs = np.array(xs, dtype=float, copy=True)
    xs[flip, quat] *= -1.0
    return xs


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix [v]x (..., 3, 3) of vectors v (..., 3): skew(v) @ w = v x w."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    a, b, c = np.moveaxis(v, -1, 0)
    return np.stack([np.stack([z, -c, b], -1), np.stack([c, z, -a], -1), np.stack([-b, a, z], -1)], -2)


def tangent(q: np.ndarray) -> np.ndarray:
    """G(q) (..., 3, 4): d theta / d q at q for theta = 2 vec(q^* (x) q'); G(q) q = 0."""
    w, v = q[..., :1], q[..., 1:]
    return 2.0 * np.concatenate([-v[..., :, None], w[..., None] * np.eye(3) - skew(v)], axis=-1)


def tangent_inverse(q: np.ndarray) -> np.ndarray:
    """Xi(q)/2 (..., 4, 3): d q / d theta of q (x) Exp(theta) at theta = 0; G(q) Xi(q)/2 = I."""
    w, v = q[..., :1], q[..., 1:]
    return 0.5 * np.concatenate([-v[..., None, :], w[..., None] * np.eye(3) + skew(v)], axis=-2)


def right_jacobian(phi: np.ndarray, inverse: bool) -> np.ndarray:
    """SO(3) right Jacobian J_r(phi) or its inverse, (..., 3, 3)."""
    th = np.linalg.norm(phi, axis=-1)[..., None, None]
    W = skew(phi)
    W2 = W @ W
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    if inverse:  # J_r^-1 = I + W/2 + (1/th^2 - (1 + cos th) / (2 th sin th)) W^2
        c2 = np.where(small, 1.0 / 12.0, 1.0 / ths**2 - (1.0 + np.cos(ths)) / (2.0 * ths * np.sin(ths)))
        return np.eye(3) + 0.5 * W + c2 * W2
    c1 = np.where(small, 0.5, (1.0 - np.cos(ths)) / ths**2)
    c2 = np.where(small, 1.0 / 6.0, (ths - np.sin(ths)) / ths**3)
    return np.eye(3) - c1 * W + c2 * W2


def error_state_map(q: np.ndarray, n: int, quat: slice) -> np.ndarray:
    """T (..., n-1, n): identity on the non-quaternion states, G(q) on the quaternion block."""
    i0 = quat.start
    T = np.zeros(q.shape[:-1] + (n - 1, n))
    T[..., np.r_[0:i0, i0 + 3 : n - 1], np.r_[0:i0, i0 + 4 : n]] = 1.0
    T[..., i0 : i0 + 3, i0 : i0 + 4] = tangent(q)
    return T


def error_covariance(x: np.ndarray, P: np.ndarray, quat: slice) -> np.ndarray:
    """A state covariance with a quaternion mapped to the (n-1)-dim error-state covariance T P T^T.

    Use it for NEES on the full state: the n x n quaternion covariance is rank-deficient (or nearly so)
    along the norm direction, the (n-1) x (n-1) error covariance is not.
    """
    T = error_state_map(x[..., quat], x.shape[-1], quat)
    return T @ P @ np.swapaxes(T, -1, -2)


def error_chart(x_true: np.ndarray, x_est: np.ndarray, P: np.ndarray, quat: slice):
    """(n-1)-dim errors x_true - x_est (attitude: theta = G(e_est) e_true, the sign-aligned true
    quaternion in the estimate's chart) and their covariance T P T^T."""
    x_true, x_est = np.asarray(x_true, dtype=float), np.asarray(x_est, dtype=float)
    i0 = quat.start
    e_est = x_est[..., quat]
    dtheta = np.einsum("...ij,...j->...i", tangent(e_est), align(x_true[..., quat], e_est))
    err = np.concatenate([x_true[..., :i0] - x_est[..., :i0], dtheta, x_true[..., i0 + 4 :] - x_est[..., i0 + 4 :]],
                         axis=-1)
    return err, error_covariance(x_est, P, quat)
