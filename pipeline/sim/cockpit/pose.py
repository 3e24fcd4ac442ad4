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


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a * b of scalar-first quaternions (b applied first: body -> jittered body)."""
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return np.array([
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    ])


def vibration(frame_times, env) -> np.ndarray:
    """Per frame (F, 4) the small rotation of the camera on its mount from engine vibration: on each
    axis a sine at ``env.vibration_hz`` (random phase, a slow random amplitude) with RMS
    ``env.vibration_deg``; identity quaternions when it is 0.  Sampled at the frame times, the
    vibration aliases into a frame-to-frame jitter the telemetry does not see."""
    t = np.asarray(frame_times, dtype=float)
    out = np.zeros((t.size, 4))
    out[:, 0] = 1.0
    if env.vibration_deg <= 0 or t.size == 0:
        return out
    rng = np.random.default_rng(env.seed + 3)
    phase = rng.uniform(0, 2 * np.pi, 3)
    wobble = 1.0 + 0.3 * np.sin(2 * np.pi * 0.7 * t[:, None] + rng.uniform(0, 2 * np.pi, 3))  # amplitude beat
    amp = np.radians(env.vibration_deg) * np.sqrt(2.0) / np.sqrt(1.0 + 0.3**2 / 2)
    rotvec = amp * wobble * np.sin(2 * np.pi * env.vibration_hz * t[:, None] + phase)
    return Rotation.from_rotvec(rotvec).as_quat(scalar_first=True)
