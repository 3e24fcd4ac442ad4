"""Covariance linear algebra, written once: symmetrise, robust square root, SPD solve, Gaussian log-density.

A covariance that round-off made slightly indefinite must never turn into NaN: every factorisation tries
Cholesky first and falls back to the eigen-decomposition of the symmetrised matrix with its eigenvalues
clipped to ``CLIP_REL * max(eig)`` (at least ``CLIP_ABS``) (:func:`clipped_eigh`).  1e-12 relative is ~1e4
float64 epsilons: below it an eigenvalue is round-off of the largest, not information.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

CLIP_REL = 1e-12
CLIP_ABS = 1e-30

__all__ = ["symmetrize", "clipped_eigh", "robust_sqrt", "solve_spd", "quadratic_logdet", "gaussian_log_likelihood"]

from estimation.fastukf_kernels import AVAILABLE as _NUMBA  # noqa: E402

if _NUMBA:
    from estimation.fastukf_kernels import quadratic_logdet_kernel


def symmetrize(P: np.ndarray) -> np.ndarray:
    """(P + P^T) / 2 over the last two axes."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def clipped_eigh(P: np.ndarray):
    """(w, V) of the symmetrised P with the eigenvalues clipped from below (module docstring)."""
    w, V = np.linalg.eigh(symmetrize(P))
    return np.maximum(w, max(CLIP_REL * max(float(w[-1]), 0.0), CLIP_ABS)), V


def robust_sqrt(P: np.ndarray) -> np.ndarray:
    """A square root S with S S^T = P: lower Cholesky, else V sqrt(w) of :func:`clipped_eigh`."""
    try:
        return np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        w, V = clipped_eigh(P)
        return V * np.sqrt(w)


def solve_spd(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Solve A Z = B for symmetric positive definite A: Cholesky, else :func:`clipped_eigh`."""
    try:
        return scipy.linalg.cho_solve((np.linalg.cholesky(A), True), B, check_finite=False)
    except np.linalg.LinAlgError:
        w, V = clipped_eigh(A)
        return V @ ((V.T @ B) / w[:, None])


def quadratic_logdet(nu: np.ndarray, S: np.ndarray):
    """(nu^T S^-1 nu, log det S) of the symmetrised S by Cholesky, or None if S is not positive definite.

    Called per sample by the innovation gate and per GPS epoch by the IMM on blocks of 1-8 rows, where
    numpy's per-call overhead is most of the cost: compiled when numba is installed (same maths).
    """
    if _NUMBA:
        ok, maha, logdet = quadratic_logdet_kernel(np.asarray(nu, dtype=float), np.asarray(S, dtype=float))
        return (maha, logdet) if ok else None
    try:
        L = np.linalg.cholesky(symmetrize(S))
    except np.linalg.LinAlgError:
        return None
    z = np.linalg.solve(L, nu)
    return float(z @ z), float(2.0 * np.sum(np.log(np.diag(L))))


def gaussian_log_likelihood(nu: np.ndarray, S: np.ndarray) -> float:
    """log N(nu; 0, S) (the IMM's model likelihood rho_j); S symmetrised, :func:`clipped_eigh` if not SPD."""
    q = quadratic_logdet(nu, S)
    if q is None:
        w, V = clipped_eigh(S)
        q = np.sum((V.T @ nu) ** 2 / w), np.sum(np.log(w))
    maha, logdet = q
    return float(-0.5 * maha - 0.5 * logdet - 0.5 * nu.shape[0] * np.log(2.0 * np.pi))
