"""0.99 confidence ellipses of the horizontal position (the paper's Figure 5).

For a Gaussian position error with covariance P (2x2), the region
``d^T P^-1 d <= chi2.ppf(p, 2)`` holds the truth with probability p; its half
axes are ``sqrt(chi2.ppf(p, 2) * eigenvalues)`` along the eigenvectors.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from estimation.consistency import confidence_ellipse

CONFIDENCE = 0.99


def horizontal_ellipses(P_pos: np.ndarray, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """Half axes (..., 2) [m] (major first) and the major axis' angle from north towards east (...,) [rad]."""
    return confidence_ellipse(np.asarray(P_pos, dtype=float)[..., :2, :2], confidence)


def inside_ellipse(error_ne: np.ndarray, P_pos: np.ndarray, confidence: float = CONFIDENCE) -> np.ndarray:
    """True where the horizontal error (..., 2) lies inside the ``confidence`` ellipse of P (..., 2+, 2+)."""
    P = np.asarray(P_pos, dtype=float)[..., :2, :2]
    d = np.asarray(error_ne, dtype=float)[..., :2]
    m2 = np.einsum("...i,...i->...", d, np.linalg.solve(P, d[..., None])[..., 0])
    return m2 <= chi2.ppf(confidence, 2)


def ellipse_outline(centre_ne: np.ndarray, half: np.ndarray, angle: float, n: int = 48) -> np.ndarray:
    """Points (n + 1, 2) north/east on one ellipse, closed."""
    s = np.linspace(0.0, 2.0 * np.pi, n + 1)
    local = np.stack([half[0] * np.cos(s), half[1] * np.sin(s)], axis=-1)
    c, si = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -si], [si, c]])
    return np.asarray(centre_ne)[:2] + local @ rot.T
