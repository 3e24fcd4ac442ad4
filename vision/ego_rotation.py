"""The camera's roll about its optical axis, frame to frame, from the video alone.

A rotation of the camera about its optical axis turns the whole image about the principal
point, whatever the lens (pinhole or fisheye: both distortions are radially symmetric), while
pitch and yaw mostly shift it.  So the in-plane rotation of a Euclidean (rotation +
translation) image alignment between consecutive frames measures the camera's rotation
increment about the optical axis, d(theta) = integral of omega . optical_axis dt, the
quantity the gyro predicts (:mod:`vision.clock_sync`).

Alignment: OpenCV's ECC (enhanced correlation coefficient, ``cv2.findTransformECC``) on
blurred, downscaled luma, about the principal point.  Pixels that do not move with the scene
(canopy frame, cockpit, lens dirt) would pull the estimate to zero: they are found as the
pixels whose value barely changes over the clip while the scene moves, and masked out.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

WIDTH = 160  # px: alignment resolution (roll is a whole-image motion; detail beyond this adds no signal)
STATIC_STD = 3.0  # DN: a scene pixel changes by more over the clip (noise + compression are ~1-2 DN)
ECC_ITERATIONS, ECC_EPS = 30, 1e-6


@dataclass(frozen=True)
class RollIncrements:
    """Image rotation between consecutive frames: ``dtheta[k]`` [rad] from ``t0[k]`` to ``t1[k]``
    [s, video clock]; ``ok[k]`` False where the alignment failed (no texture, a cut)."""

    t0: np.ndarray
    t1: np.ndarray
    dtheta: np.ndarray
    ok: np.ndarray


def _gray(y: np.ndarray) -> tuple[np.ndarray, float]:
    scale = WIDTH / y.shape[1]
    small = cv2.resize(y, (WIDTH, max(int(round(y.shape[0] * scale)), 8)), interpolation=cv2.INTER_AREA)
    return cv2.GaussianBlur(small.astype(np.float32), (5, 5), 1.2), scale


def static_mask(frames: list[np.ndarray]) -> np.ndarray:
    """uint8 mask (255 = use) of the pixels that change over the sampled frames."""
    stack = np.stack(frames)
    moving = stack.std(axis=0) > STATIC_STD
    return cv2.erode(moving.astype(np.uint8) * 255, np.ones((5, 5), np.uint8))


def _about_centre(theta: float, tx: float, ty: float, c: np.ndarray) -> np.ndarray:
    cth, sth = np.cos(theta), np.sin(theta)
    R = np.array([[cth, -sth], [sth, cth]], np.float32)
    return np.hstack([R, (c - R @ c + np.array([tx, ty])).reshape(2, 1)]).astype(np.float32)


def align_roll(prev: np.ndarray, cur: np.ndarray, mask: np.ndarray, centre: np.ndarray,
               guess: float = 0.0) -> float | None:
    """In-plane rotation [rad, image x right / y down] taking ``prev`` onto ``cur``, or None."""
    warp = _about_centre(guess, 0.0, 0.0, centre)
    try:
        _, warp = cv2.findTransformECC(prev, cur, warp, cv2.MOTION_EUCLIDEAN,
                                       (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, ECC_ITERATIONS, ECC_EPS),
                                       mask, 1)
    except cv2.error:
        return None
    return float(np.arctan2(warp[1, 0], warp[0, 0]))


def roll_increments(frames, principal_point: tuple[float, float], progress=None) -> RollIncrements:
    """Roll increments of a frame sequence (``frames``: objects with ``.y`` luma and ``.pts_time``)."""
    grays, times = [], []
    for fr in frames:
        g, scale = _gray(fr.y)
        grays.append(g)
        times.append(fr.pts_time)
        if progress is not None:
            progress(1)
    n = len(grays)
    if n < 2:
        empty = np.zeros(0)
        return RollIncrements(empty, empty, empty, np.zeros(0, bool))
    sample = [grays[i] for i in np.linspace(0, n - 1, min(n, 40)).astype(int)]
    mask = static_mask(sample)
    centre = np.asarray(principal_point, np.float32) * scale
    dtheta = np.full(n - 1, np.nan)
    guess = 0.0
    for k in range(n - 1):
        a = align_roll(grays[k], grays[k + 1], mask, centre, guess)
        if a is not None:
            dtheta[k] = a
            guess = a  # roll rate is smooth: the last increment is the best first guess
    t = np.asarray(times, float)
    return RollIncrements(t[:-1], t[1:], dtheta, np.isfinite(dtheta))
