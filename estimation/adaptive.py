"""AUKF-CS: adaptive UKF by covariance scaling, paper eq. (13)-(14).

At every GPS epoch k the GPS innovation nu_k (eq. 12, computed before the update, so
it does not depend on R) is compared with the mean of the N previous ones:

    s_k = nu_k^T nu_k / ((1/N) sum_{j=k-N}^{k-1} nu_j^T nu_j)        (13)
    R_k^s = max(s_k, 1) R_k                                            (14)

and only the GPS block of R is replaced by R^s (the paper: "we modify only the GPS
components of R_k").  Choices stated:

* The window holds the previous N GPS innovations of this run (default N = 10, two
  seconds at 5 Hz), whether or not they were themselves scaled.  Until N of them
  exist, s_k = 1 (no scaling): eq. (13) needs N previous values.
* A GPS sample skipped for NaN does not enter the window.
* Between GPS epochs the filter is the plain UKF (paper, section 4).

The run loop is :func:`estimation.run.run_aukf`; the functions here are the maths.
"""

from __future__ import annotations

from collections import deque

import numpy as np

DEFAULT_WINDOW = 10


def scale_factor(nu_k: np.ndarray, previous: np.ndarray) -> float:
    """Eq. (13): s_k from the current innovation (m,) and the N previous ones (N, m)."""
    previous = np.asarray(previous, dtype=float)
    nu_k = np.asarray(nu_k, dtype=float)
    denom = np.mean(np.sum(previous * previous, axis=-1))
    if not denom > 0.0:  # a perfect (noise-free) history: any innovation is "large"
        return 1.0 if not np.any(nu_k) else np.inf
    return float(nu_k @ nu_k / denom)


def scaled_covariance(R: np.ndarray, s_k: float) -> np.ndarray:
    """Eq. (14): R^s = max(s_k, 1) R (capped at 1e12 R so that R^s stays finite)."""
    return min(max(s_k, 1.0), 1e12) * R


class ScaleWindow:
    """The sliding window of eq. (13): feed each GPS innovation, get s_k."""

    def __init__(self, N: int = DEFAULT_WINDOW):
        if int(N) < 1:
            raise ValueError(f"AUKF-CS window N must be >= 1, got {N}")
        self.N = int(N)
        self._history: deque[np.ndarray] = deque(maxlen=self.N)

    def s_k(self, nu_k: np.ndarray) -> float:
        """s_k for this innovation (1 while fewer than N previous exist); then remember it."""
        s = scale_factor(nu_k, np.array(self._history)) if len(self._history) == self.N else 1.0
        self._history.append(np.array(nu_k, dtype=float))
        return s
