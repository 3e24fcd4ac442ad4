"""The graph's starting path, dead-reckoned without GPS (docs/graph.md, "Initialisation").

Attitude: the AHRS quaternion (slerp) at each keyframe.  Velocity: the TAS along the body x
axis turned into NED (no wind, no angle of attack: a few m/s off, well inside what the first
Levenberg-Marquardt iterations move).  Position: the integral of that velocity from the start,
the down component from the baro.  The horizontal drift of such a path (wind x time) is removed
per batch window by the median of GPS - path over the window, a statistic that stays put as
long as fewer than half of the window's fixes are faulty.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from estimation import model


def slerp_quaternions(t_q: np.ndarray, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Unit quaternions (scalar first) of the samples (t_q, q) at the times t (clamped to the span)."""
    rot = Rotation.from_quat(q, scalar_first=True)
    return Slerp(t_q, rot)(np.clip(t, t_q[0], t_q[-1])).as_quat(scalar_first=True)


def dead_reckoned(t: np.ndarray, ahrs, tas, baro, start_ne: np.ndarray):
    """Attitude (K, 4), NED velocity (K, 3) and position (K, 3) at the keyframes t (K,)."""
    q = slerp_quaternions(ahrs.times, ahrs.values, t)
    speed = np.interp(t, tas.times, tas.values[:, 0])
    vel = model.rotation_body_to_ned(q)[:, :, 0] * speed[:, None]
    pos = np.zeros((len(t), 3))
    steps = 0.5 * (vel[1:, :2] + vel[:-1, :2]) * np.diff(t)[:, None]
    pos[:, :2] = start_ne + np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])
    pos[:, 2] = -np.interp(t, baro.times, baro.values[:, 0])
    return q, vel, pos


def median_shift(t: np.ndarray, pos: np.ndarray, gps) -> np.ndarray:
    """Horizontal shift (2,) of the path onto the GPS fixes of its span: median of GPS - path."""
    sel = (gps.times >= t[0]) & (gps.times <= t[-1])
    if not sel.any():
        return np.zeros(2)
    path = np.stack([np.interp(gps.times[sel], t, pos[:, i]) for i in range(2)], axis=1)
    return np.median(gps.values[sel] - path, axis=0)
