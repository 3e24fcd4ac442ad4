"""Smoother 4's path between keyframes (docs/graph.md, "Output").

Position: the cubic Hermite curve through the keyframe positions with the keyframe NED velocities
as tangents (error ~ dt^4 |p''''| / 384; a chord, as linear interpolation gives, cuts a 9 g turn
flown at 90 m/s by ~0.1 m over 0.1 s).  Attitude: slerp.  Velocity, biases and the position
covariance: linear.
"""

from __future__ import annotations

import numpy as np

from estimation import model
from estimation.graph.initial import slerp_quaternions


def hermite(t_k: np.ndarray, p: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation of p (K, m) with derivatives v (K, m) at the times t (n,)."""
    i = np.clip(np.searchsorted(t_k, t, side="right") - 1, 0, len(t_k) - 2)
    h = (t_k[i + 1] - t_k[i])[:, None]
    s = ((t - t_k[i])[:, None]) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p[i] + h10 * h * v[i] + h01 * p[i + 1] + h11 * h * v[i + 1]


def densify(t_k: np.ndarray, x: np.ndarray, vel_ned: np.ndarray, P_pos: np.ndarray, t: np.ndarray):
    """States (n, 16) and position covariances (n, 3, 3) at the times t from the keyframe solution."""
    out = np.empty((len(t), model.N_STATE))
    out[:, model.QUAT] = slerp_quaternions(t_k, x[:, model.QUAT], t)
    out[:, model.POS] = hermite(t_k, x[:, model.POS], vel_ned, t)
    v = np.stack([np.interp(t, t_k, vel_ned[:, j]) for j in range(3)], axis=1)
    out[:, model.VEL] = np.einsum("kji,kj->ki", model.rotation_body_to_ned(out[:, model.QUAT]), v)
    for j in range(10, model.N_STATE):
        out[:, j] = np.interp(t, t_k, x[:, j])
    P = np.stack([np.interp(t, t_k, P_pos[:, a, b]) for a in range(3) for b in range(3)], axis=1)
    return out, P.reshape(-1, 3, 3)
