"""Keyframe position marginals of a solved graph, from its sparse information matrix.

At the solution the linearised graph is J dx = r with the noise models baked into J (whitened);
the information is H = J^T J and the marginal covariance of a variable block is that block of
H^-1.  GTSAM's ``Marginals`` eliminates H by Cholesky and refuses a system whose condition is
too poor for it ("indeterminate linear system"): a flight that ends inside a long GPS-denied
stretch has a position known to tens of metres (information ~1e-3 /m^2) beside bias random
walks pinned to 1e-5 rad/s (~1e10), a well-posed problem that its pivot test rejects.  With
each keyframe's variables next to each other, H of a keyframe chain (IMU factors join only
consecutive keyframes, every other factor is unary) is a band matrix of half-bandwidth < 30;
LAPACK's banded Cholesky (``scipy.linalg.cholesky_banded``, H = U^T U) factorises it in
O(n b^2), and the entries of H^-1 inside the band follow from U by the Takahashi recursion
(Takahashi, Fagan & Chen 1973), also O(n b^2) (a compiled loop):

    S_ij = (delta_ij / U_ii - sum_{k=i+1}^{i+b} U_ik S_kj) / U_ii,   j = i+b .. i,  i = n-1 .. 0

the diagonal 3x3 blocks of the translations are read from there.
"""

from __future__ import annotations

import gtsam
import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.linalg import cholesky_banded

_DIMS = {"x": 6, "v": 3, "b": 6, "o": 2}  # Pose3 tangent [rotation, translation], NED velocity, IMU bias, GPS offset


def _dim(key) -> int:
    return _DIMS[chr(gtsam.Symbol(key).chr())]


def _chain_order(keys) -> tuple[np.ndarray, dict[int, int]]:
    """GTSAM's default column order is by key (every bias, then every velocity, every pose); the
    permutation ``perm`` (new column -> old) puts each keyframe's variables together, so that H of
    a keyframe chain is banded and factorises without fill-in beyond the band; ``at`` is each
    key's first column in the new order."""
    keys = sorted(keys)
    old = dict(zip(keys, np.cumsum([0] + [_dim(k) for k in keys[:-1]]), strict=True))
    chain = sorted(keys, key=lambda k: (gtsam.Symbol(k).index(), chr(gtsam.Symbol(k).chr())))
    perm = np.concatenate([old[k] + np.arange(_dim(k)) for k in chain])
    at = dict(zip(chain, np.cumsum([0] + [_dim(k) for k in chain[:-1]]), strict=True))
    return perm, at


def translation_marginals(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, pose_keys) -> np.ndarray:
    """(K, 3, 3) marginal covariance of the translation (body axes, right perturbation) of each pose key."""
    gfg = graph.linearize(values)
    ij = np.asarray(gfg.sparseJacobian_())
    rows, cols, vals = ij[0].astype(np.int64) - 1, ij[1].astype(np.int64) - 1, ij[2]
    perm, at = _chain_order(values.keys())
    n = len(perm)
    keep = cols < n  # the last column is the right-hand side
    J = sp.csc_matrix((vals[keep], (rows[keep], cols[keep])), shape=(int(rows.max()) + 1, n))[:, perm]
    H = (J.T @ J).tocoo()
    b = int(np.max(H.col - H.row))
    upper = H.row <= H.col
    ab = np.zeros((b + 1, n))  # LAPACK upper band storage: ab[b + i - j, j] = H[i, j]
    np.add.at(ab, (b + H.row[upper] - H.col[upper], H.col[upper]), H.data[upper])
    try:
        cb = cholesky_banded(ab)
    except np.linalg.LinAlgError as exc:
        raise RuntimeError(f"position marginals: the information matrix is not positive definite ({exc})") from exc
    S = _band_inverse(cb)  # S[i, d] = (H^-1)[i, i + d]
    first = np.array([at[k] + 3 for k in pose_keys])  # first translation column of each pose
    P = np.empty((len(first), 3, 3))
    for a in range(3):
        for c in range(3):
            P[:, a, c] = S[first + min(a, c), abs(a - c)]
    return P


@njit(cache=True)
def _band_inverse(cb):
    """Entries of H^-1 within the band from the upper banded Cholesky factor ``cb`` (LAPACK storage)."""
    b, n = cb.shape[0] - 1, cb.shape[1]
    S = np.zeros((n, b + 1))
    for i in range(n - 1, -1, -1):
        uii = cb[b, i]
        m = min(b, n - 1 - i)
        for d in range(m, 0, -1):  # S_ij, j = i + d
            j = i + d
            acc = 0.0
            for kk in range(1, m + 1):  # U_ik S_kj, k = i + kk (S symmetric: stored for k <= j)
                k = i + kk
                acc += cb[b - kk, k] * (S[k, j - k] if k <= j else S[j, k - j])
            S[i, d] = -acc / uii
        acc = 0.0
        for kk in range(1, m + 1):
            acc += cb[b - kk, i + kk] * S[i, kk]
        S[i, 0] = (1.0 / uii - acc) / uii
    return S
