"""Keyframe times of the graph and the IMU sub-steps between them (docs/graph.md, "Keyframes").

Keyframes sit at every GPS and camera stamp (so those factors need no interpolation) and are
filled in evenly wherever two keyframes are more than ``1 / rate`` apart.  The IMU is
piecewise linear between its stamps (as the filters' RK4 reads it); every interval between
consecutive IMU stamps or keyframes becomes one sub-step integrated with its midpoint value
(the midpoint rule on the linear input: exact for a constant input rate of change).  GTSAM applies a
step's specific force with the rotation at the step's start; ``factors.start_frame_acceleration`` turns
the midpoint value into that frame (docs/graph.md, "IMU steps").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MERGE_TOL = 1e-3  # s: stamps closer than this share a keyframe (<= 0.09 m at 90 m/s)


def keyframe_times(t_start: float, t_end: float, anchors: np.ndarray, rate: float) -> np.ndarray:
    """Sorted keyframe times in [t_start, t_end]: the anchors (merged within MERGE_TOL), gaps filled to <= 1/rate."""
    a = np.asarray(anchors, dtype=float)
    a = a[(a > t_start + MERGE_TOL) & (a < t_end - MERGE_TOL)]
    a = np.unique(np.r_[t_start, a, t_end])
    keep = np.r_[True, np.diff(a) > MERGE_TOL]
    a = a[keep]
    a[-1] = t_end
    gaps = np.diff(a)
    n_fill = np.maximum(np.ceil(gaps * rate - 1e-9).astype(int), 1)  # sub-intervals per gap
    starts = np.repeat(a[:-1], n_fill)
    steps = np.repeat(gaps / n_fill, n_fill)
    offsets = np.arange(n_fill.sum()) - np.repeat(np.cumsum(n_fill) - n_fill, n_fill)
    return np.r_[starts + offsets * steps, t_end]


def nearest_keyframe(kf: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index of the keyframe nearest to each time t."""
    i = np.clip(np.searchsorted(kf, t), 1, len(kf) - 1)
    return np.where(np.abs(kf[i - 1] - t) <= np.abs(kf[i] - t), i - 1, i)


@dataclass(frozen=True)
class ImuSteps:
    """IMU sub-steps: ``interval (S,)`` keyframe interval index, ``u (S, 6)`` midpoint input, ``dt (S,)``."""

    interval: np.ndarray
    u: np.ndarray
    dt: np.ndarray


def imu_steps(t_u: np.ndarray, u: np.ndarray, kf: np.ndarray) -> ImuSteps:
    """Split the piecewise-linear IMU signal at its stamps and the keyframes (midpoint rule)."""
    inside = (t_u > kf[0]) & (t_u < kf[-1])
    b = np.union1d(kf, t_u[inside])
    b = b[np.r_[True, np.diff(b) > 1e-9]]
    mid = 0.5 * (b[:-1] + b[1:])
    u_mid = np.stack([np.interp(mid, t_u, u[:, i]) for i in range(u.shape[1])], axis=1)
    interval = np.clip(np.searchsorted(kf, mid) - 1, 0, len(kf) - 2)
    return ImuSteps(interval=interval, u=u_mid, dt=np.diff(b))
