"""Innovation gating: a chi-square test of each sensor's normalised innovation before it is assimilated.

Each sample of a measurement vector (one sensor's block ``sl``) is tested on its own:

    d^2 = nu_sl^T S_sl^-1 nu_sl  <=  chi2_m^-1(1 - alpha),   alpha = 2 (1 - Phi(n_sigma))

with nu = y - y_hat the innovation (eq. 12) and S = P_yy + R its predicted covariance, m the
block's degrees of freedom (a quaternion block: 3, the rotation; its radial component carries
no attitude information, see :func:`estimation.measurements.euler_to_quaternion_ut`).  The
threshold is the chi-square quantile with the two-sided tail of an ``n_sigma`` normal
deviate, so a one-dimensional sensor is gated at exactly n_sigma standard deviations, as the
innovation consistency checks of PX4's EKF2 (default 5 sigma for GPS position) do.  A sample
that fails is not assimilated (the state does not move) and is counted as rejected; the others
of the same instant are assimilated together, which equals assimilating the sub-vector (the
unscented prediction of a subset of rows is the subset of the prediction).

Why per sensor and not on the stacked vector: an outlier in one sensor must not take the
others of the same instant with it, and a large vector hides one bad block in its many
degrees of freedom.  A false rejection costs one sample: at 5 sigma the probability is
5.7e-7 per sample for a consistent sensor.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.stats import chi2, norm

from estimation.linalg import quadratic_logdet


@lru_cache(maxsize=64)
def gate_threshold(n_sigma: float, dof: int) -> float:
    """chi2 quantile for ``dof`` degrees of freedom with the two-sided tail of an n_sigma normal deviate."""
    return float(chi2.isf(2.0 * norm.sf(float(n_sigma)), int(dof)))


def block_nis(nu: np.ndarray, S: np.ndarray) -> float:
    """nu^T S^-1 nu of one block (Cholesky; a non-positive-definite S gives +inf: not trusted)."""
    q = quadratic_logdet(nu, S)
    return np.inf if q is None else q[0]


def accepted_samples(nu: np.ndarray, S: np.ndarray, slices, quat_slices, n_sigma: float | None,
                     names=(), exempt=()) -> np.ndarray:
    """Per sample of the vector (its ``slices``): True if it passes the gate (all True if ``n_sigma`` is None).

    Samples of the streams in ``exempt`` (by their ``names``) always pass.
    """
    ok = np.ones(len(slices), dtype=bool)
    if n_sigma is None:
        return ok
    quat = {(q.start, q.stop) for q in quat_slices}
    for i, sl in enumerate(slices):
        if names and names[i] in exempt:
            continue
        dof = (sl.stop - sl.start) - ((sl.start, sl.stop) in quat)
        ok[i] = block_nis(nu[sl], S[sl, sl]) <= gate_threshold(n_sigma, dof)
    return ok


def rows_of(slices, keep: np.ndarray) -> np.ndarray:
    """Indices of the rows of the kept samples (ascending)."""
    return np.concatenate([np.arange(sl.start, sl.stop) for sl, k in zip(slices, keep, strict=True) if k]
                          or [np.zeros(0, dtype=int)]).astype(int)
