"""Two-filter smoother combination, paper eq. (17)-(18) (Fraser & Potter 1969).

The smoothed estimate at t_k fuses a forward and a backward estimate of x_k that
must rest on *disjoint* sets of measurements:

* correct Fraser-Potter (default everywhere in racepath): forward *filtered*
  x^f_{k|k} (y_1..y_k) with backward *predicted* x^b_{k|k+1} (y_{k+1}..y_N);
* the paper's literal eq. (17)-(18): forward filtered with backward *filtered*
  x^b_{k|k} (y_k..y_N), which counts y_k twice and is overconfident.

Which backward estimate is passed in is the caller's choice; this module only
fuses.  Eq. (17)-(18) are evaluated in the algebraically equal covariance form

    K   = P^f (P^f + P^b)^-1
    x^s = x^f + K (x^b - x^f)                                   # eq. (18)
    P^s = (I - K) P^f (I - K)^T + K P^b K^T                     # eq. (17), Joseph form

which needs no inverse of P^f or P^b themselves (a backward filter started from a
huge prior has P^b ~ 1e8, a quaternion block is nearly singular along its norm),
only of the well-conditioned sum, and is PSD by construction.

Quaternions (state slice ``quat``): an information-form fusion of the 4 raw
components would weight the unit-norm direction, which carries no attitude
information, by whatever tiny variance the filters happen to leave there.  We fuse
in a 3-dof attitude error instead: each estimate's quaternion covariance is mapped
to the body-frame rotation-vector tangent at its own mean (the map annihilates the
norm direction), the backward attitude is expressed relative to the (sign-aligned)
forward one, e = Log(q_f^* (x) q_b), with the right Jacobian J_r^-1(e) for its
covariance, the n-1 dimensional error states are fused, and the result is mapped
back: q_s = q_f (x) Exp(delta_s), renormalised by construction.  The returned P^s
has rank n-1 (zero variance along q_s itself, the unit-norm constraint); its
attitude block is ``Xi(q_s)/2 P_theta Xi(q_s)^T/2``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from estimation.attitude import align, error_state_map, right_jacobian, tangent_inverse, unit
from estimation.gating import gate_threshold
from estimation.linalg import symmetrize

__all__ = [
    "two_filter_combine",
    "fusion_keep",
    "information_combine",
]


def _combine_vector_space(x_f, P_f, x_b, P_b, gate=None):
    """Eq. (17)-(18) in covariance (Joseph) form on (..., n), (..., n, n).

    ``gate = (n_sigma, blocks)``: the backward estimate is a measurement of x_k with R = P_b; each
    block's part of d = x_b - x_f is tested against S = P_f + P_b (:func:`fusion_keep`) and only the
    blocks that pass are fused (the marginal measurement H x_b, R = H P_b H^T).  Returns
    (x_s, P_s, keep (..., n_blocks) or None).
    """
    n = P_f.shape[-1]
    S = P_f + P_b
    d = x_b - x_f
    keep = None
    if gate is None:
        KT = np.linalg.solve(S, P_f)  # K^T = S^-1 P_f (S, P_f symmetric)
    else:
        keep = fusion_keep(d, S, *gate)
        m = np.zeros(keep.shape[:-1] + (n,), dtype=bool)
        for i, sl in enumerate(gate[1]):
            m[..., sl] = keep[..., i, None]
        mm = m[..., :, None] & m[..., None, :]
        # rejected rows/columns of S replaced by the identity, their gain columns zeroed: K = P_f H^T (H S H^T)^-1 H
        S_m = np.where(mm, S, 0.0) + np.where(m, 0.0, 1.0)[..., None] * np.eye(n)
        KT = np.linalg.solve(S_m, np.where(m[..., :, None], P_f, 0.0))
    K = np.swapaxes(KT, -1, -2)
    x_s = x_f + np.einsum("...ij,...j->...i", K, d)  # eq. (18)
    I_K = np.eye(n) - K
    P_s = I_K @ P_f @ np.swapaxes(I_K, -1, -2) + K @ P_b @ KT  # eq. (17)
    return x_s, symmetrize(P_s), keep


def fusion_keep(d, S, n_sigma: float, blocks) -> np.ndarray:
    """(..., n_blocks) bool: block b of the forward/backward difference passes the innovation gate.

    Eq. (17)-(18) are the product of two *independent* Gaussian estimates of x_k; if both filters'
    models hold, d = x_b - x_f ~ N(0, P_f + P_b) (the two-filter innovation: the backward estimate
    is a measurement of x_k with R = P_b).  The test is the one every sensor sample gets
    (:func:`estimation.gating.gate_threshold`: chi-square of the block's dof at the two-sided
    n_sigma tail).  A block that fails says one filter's model failed there (a backward filter
    that started inside a jammed window and locked onto it: 100 m off with a 1 m sigma); the
    backward estimate of that block is then not fused, so the smoothed block is the forward one.
    """
    keep = np.empty(d.shape[:-1] + (len(blocks),), dtype=bool)
    for i, sl in enumerate(blocks):
        Sb = symmetrize(S[..., sl, sl])
        db = d[..., sl]
        nis = np.einsum("...i,...i->...", db, np.linalg.solve(Sb, db[..., None])[..., 0])
        keep[..., i] = np.isfinite(nis) & (nis <= gate_threshold(n_sigma, sl.stop - sl.start))
    return keep


def information_combine(x_f, P_f, y_b, Y_b):
    """Eq. (17)-(18) with the backward estimate in information form.

    ``Y_b`` (..., n, n) is the backward information matrix (``P_b^-1``, may be
    singular: a diffuse backward filter starts from ``Y_b = 0``), ``y_b = Y_b x_b``.
    Returns ``x_s, P_s`` with ``P_s = (P_f^-1 + Y_b)^-1 = (I + P_f Y_b)^-1 P_f`` and
    ``x_s = P_s (P_f^-1 x_f + y_b) = x_f + P_s (y_b - Y_b x_f)``.
    """
    n = P_f.shape[-1]
    P_s = symmetrize(np.linalg.solve(np.eye(n) + P_f @ Y_b, P_f))  # eq. (17)
    x_s = x_f + np.einsum("...ij,...j->...i", P_s, y_b - np.einsum("...ij,...j->...i", Y_b, x_f))  # eq. (18)
    return x_s, P_s


def _rot(q):
    return Rotation.from_quat(np.reshape(q, (-1, 4)), scalar_first=True)


def two_filter_combine(x_f, P_f, x_b, P_b, quat: slice | None = None, gate=None):
    """Fuse forward and backward estimates, eq. (17)-(18), optionally with a quaternion.

    Parameters
    ----------
    x_f, x_b : (..., n) forward and backward means at the same instants.
    P_f, P_b : (..., n, n) their covariances.  Pass the backward *predicted* estimate
        for the correct Fraser-Potter smoother, the backward *filtered* one for the
        paper's literal form (module docstring).
    quat : slice of 4 quaternion components (``estimation.model.QUAT``) or None for a
        plain vector space.  With a quaternion the backward q is sign-aligned to the
        forward one (q and -q are the same attitude), fusion happens in a 3-dof attitude
        error, and q_s comes back unit-norm.
    gate : None, or (n_sigma, blocks) with ``blocks`` slices of the fused vector (with a
        quaternion: of the n-1 error state, attitude as a rotation vector at the quaternion's
        place): each block of the backward estimate is fused only if the forward/backward
        difference passes the n_sigma gate there (:func:`fusion_keep`).

    Returns
    -------
    x_s (..., n), P_s (..., n, n); with ``gate`` also keep (..., n_blocks) bool.
    """
    x_f, P_f, x_b, P_b = (np.asarray(a, dtype=float) for a in (x_f, P_f, x_b, P_b))
    if quat is None:
        x_s, P_s, keep = _combine_vector_space(x_f, P_f, x_b, P_b, gate)
        return (x_s, P_s) if gate is None else (x_s, P_s, keep)
    n = x_f.shape[-1]
    batch = x_f.shape[:-1]
    i0 = quat.start
    q_f = unit(x_f[..., quat])
    q_b = unit(x_b[..., quat])
    # align q / -q of the backward estimate with the forward one; the sign flip of q_b
    # flips the quaternion rows/columns of P_b, which G(q_b) P G(q_b)^T absorbs
    sign = np.where(np.sum(q_f * q_b, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    q_b = sign * q_b
    D = np.ones(batch + (n,))
    D[..., quat] = sign
    P_b = D[..., :, None] * P_b * D[..., None, :]

    # backward attitude relative to the forward one, in the forward body tangent
    d = (_rot(q_f).inv() * _rot(q_b)).as_rotvec().reshape(batch + (3,))
    T_f = error_state_map(q_f, n, quat)
    T_b = error_state_map(q_b, n, quat)
    Jb = np.broadcast_to(np.eye(n - 1), batch + (n - 1, n - 1)).copy()
    Jb[..., i0 : i0 + 3, i0 : i0 + 3] = right_jacobian(d, inverse=True)  # Log(Exp(d)Exp(eps)) ~ d + J_r^-1 eps
    Pe_f = T_f @ P_f @ np.swapaxes(T_f, -1, -2)
    Tb = Jb @ T_b
    Pe_b = Tb @ P_b @ np.swapaxes(Tb, -1, -2)
    other = np.r_[0:i0, i0 + 4 : n]
    e_f = np.zeros(batch + (n - 1,))
    e_b = np.zeros(batch + (n - 1,))
    e_f[..., np.r_[0:i0, i0 + 3 : n - 1]] = x_f[..., other]
    e_b[..., np.r_[0:i0, i0 + 3 : n - 1]] = x_b[..., other]
    e_b[..., i0 : i0 + 3] = d

    e_s, Pe_s, keep = _combine_vector_space(e_f, Pe_f, e_b, Pe_b, gate)  # eq. (17)-(18) on the error state

    delta = e_s[..., i0 : i0 + 3]
    q_s = (_rot(q_f) * Rotation.from_rotvec(delta.reshape(-1, 3))).as_quat(scalar_first=True).reshape(batch + (4,))
    q_s = align(q_s, q_f)
    # re-centre the attitude error at q_s: q_f Exp(delta + eta) ~ q_s Exp(J_r(delta) eta)
    Js = np.broadcast_to(np.eye(n - 1), batch + (n - 1, n - 1)).copy()
    Js[..., i0 : i0 + 3, i0 : i0 + 3] = right_jacobian(delta, inverse=False)
    Pe_s = Js @ Pe_s @ np.swapaxes(Js, -1, -2)
    U = np.swapaxes(error_state_map(q_s, n, quat), -1, -2)  # (n, n-1) with the wrong quaternion block
    U[..., i0 : i0 + 4, i0 : i0 + 3] = tangent_inverse(q_s)
    x_s = np.empty(batch + (n,))
    x_s[..., other] = e_s[..., np.r_[0:i0, i0 + 3 : n - 1]]
    x_s[..., quat] = q_s
    P_s = U @ Pe_s @ np.swapaxes(U, -1, -2)
    return (x_s, symmetrize(P_s)) if gate is None else (x_s, symmetrize(P_s), keep)
