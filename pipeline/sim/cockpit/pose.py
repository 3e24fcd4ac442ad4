"""Aircraft pose at the video's frame times from the high-rate truth."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

MAX_EXTRAPOLATION = 2.0  # s: frames this far outside the truth are flown straight and level


def interpolate_poses(times, positions_ned, quats_body_to_ned, frame_times, rate_step: float = 1e-3):
    """Positions (F, 3) by linear interpolation, attitudes (F, 4) by slerp, body rates (F, 3)
    [rad/s] from the slerped attitude over +-``rate_step`` s, at ``frame_times`` (F,).

    Frame times up to MAX_EXTRAPOLATION outside the truth (a camera that starts before the
    logger) get the end's attitude and its velocity extrapolated, with zero rates.
    Raises ValueError for non-increasing truth times or frames further outside."""
    t = np.asarray(times, dtype=float)
    tf = np.asarray(frame_times, dtype=float)
    p = np.asarray(positions_ned, dtype=float)
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("pose: truth times must be strictly increasing with at least 2 samples")
    if tf.size and (tf.min() < t[0] - MAX_EXTRAPOLATION or tf.max() > t[-1] + MAX_EXTRAPOLATION):
        raise ValueError(
            f"pose: frame times [{tf.min():.3f}, {tf.max():.3f}] s outside the truth [{t[0]:.3f}, {t[-1]:.3f}] s"
        )
    inside = np.clip(tf, t[0], t[-1])
    pos = np.stack([np.interp(inside, t, p[:, i]) for i in range(3)], axis=-1)
    # straight flight before the first and after the last truth sample
    v0 = (p[1] - p[0]) / (t[1] - t[0])
    v1 = (p[-1] - p[-2]) / (t[-1] - t[-2])
    pos += np.minimum(tf - t[0], 0.0)[:, None] * v0 + np.maximum(tf - t[-1], 0.0)[:, None] * v1
    slerp = Slerp(t, Rotation.from_quat(np.asarray(quats_body_to_ned, dtype=float), scalar_first=True))
    rot = slerp(inside)
    lo_t = np.clip(inside - rate_step, t[0], t[-1])
    hi_t = np.clip(inside + rate_step, t[0], t[-1])
    rates = (slerp(lo_t).inv() * slerp(hi_t)).as_rotvec() / (hi_t - lo_t)[:, None]  # R_lo^T R_hi
    rates[(tf < t[0]) | (tf > t[-1])] = 0.0
    return pos, rot.as_quat(scalar_first=True), rates
