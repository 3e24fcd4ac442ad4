"""The video clock against the telemetry clock: the offset o with t_telemetry = t_pts - o.

The video measures the camera's roll increments about its optical axis frame to frame
(:mod:`vision.ego_rotation`); the gyro predicts them: with W(t) the integral of
omega_body . a (a = the optical axis in body axes), the image turns by
-(W(t1 - o) - W(t0 - o)) between the frames at t0 and t1 (the scene turns against the
camera).  Race flying rolls hard and often, so this signal is rich.

1. Coarse: normalised cross-correlation of the video increments with the gyro increments
   on the frame grid, over every lag that places the whole video inside the log (one FFT).
2. Fine: the offset minimising the squared misfit with the gyro integral evaluated at the
   exact (sub-frame) times, with a free scale and rate bias (linear least squares profiled
   out), by a bounded scalar search within one frame step of the coarse peak.
3. Uncertainty: Gauss-Newton sigma of the offset from the residual variance, inflated by the
   residuals' correlation time (effective sample count), so it is not optimistic.

A peak that is not significantly the best (another lag, e.g. the same manoeuvre a lap later,
fits almost as well: F-test of the residual variances) or a weak correlation (video outside the
log, or too little rotation) is refused with :class:`SyncError` rather than guessed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.optimize import minimize_scalar
from scipy.signal import fftconvolve
from scipy.stats import f as f_dist

# A true match explains most of the increments' variance (rho^2 >= 0.64).  Measured on rendered
# clips: > 0.95 at the true offset, 0.43-0.63 at the best wrong one of a 4 s clip (docs/vision.md).
MIN_CORRELATION = 0.8
# The best offset must fit significantly better than the best one elsewhere (farther than
# SEPARATION): an F-test of the two residual variances on the effective sample count, at this level.
SIGNIFICANCE = 1e-3
SEPARATION = 1.0  # s: lags closer than this belong to the same peak


class SyncError(ValueError):
    """The offset cannot be told from this video and log (message says why)."""


@dataclass(frozen=True)
class SyncResult:
    offset: float  # [s] t_telemetry = t_pts - offset
    sigma: float  # [s] 1-sigma
    correlation: float  # coarse normalised correlation at the peak
    runner_up: float  # best correlation of another peak (lap repetition, ...)
    scale: float  # fitted gain of the gyro prediction (1 for a well-described optical axis)
    n_frames: int
    method: str = "roll increments vs gyro"


def gyro_roll_integral(t_imu: np.ndarray, omega_body: np.ndarray, axis_body: np.ndarray) -> np.ndarray:
    """W(t_imu): integral of omega . axis [rad] (trapezoid, W = 0 at the first sample)."""
    return cumulative_trapezoid(omega_body @ np.asarray(axis_body, float), t_imu, initial=0.0)


def _sliding_sums(x: np.ndarray, n: int) -> np.ndarray:
    c = np.concatenate([[0.0], np.cumsum(x)])
    return c[n:] - c[:-n]


def coarse_offsets(t0, t1, dtheta, ok, t_imu, W) -> tuple[np.ndarray, np.ndarray]:
    """Normalised correlation against every admissible offset: (offsets [s], ncc)."""
    h = float(np.median(t1 - t0))
    n = len(dtheta)
    grid = np.arange(t_imu[0], t_imu[-1] - h, h)
    g = -np.diff(np.interp(np.append(grid, grid[-1] + h), t_imu, W))  # gyro increments on the grid
    if len(g) < n:
        raise SyncError(f"the video ({n * h:.1f} s) is longer than the telemetry ({t_imu[-1] - t_imu[0]:.1f} s)")
    v = np.where(ok, dtheta, 0.0)
    w = ok.astype(float)
    v = np.where(ok, v - v[ok].mean(), 0.0)
    num = fftconvolve(g, v[::-1], mode="valid")  # sum_k v_k g_{l+k}
    s1 = fftconvolve(g, w[::-1], mode="valid")
    s2 = fftconvolve(g**2, w[::-1], mode="valid")
    var_g = np.maximum(s2 - s1**2 / w.sum(), 1e-30)
    ncc = num / (np.sqrt(var_g) * np.sqrt(np.sum(v**2)) + 1e-30)
    lags = np.arange(len(ncc))
    offsets = t0[0] - (grid[0] + lags * h)
    return offsets, ncc


def _misfit(offset, t0, t1, dtheta, t_imu, W):
    pred = -(np.interp(t1 - offset, t_imu, W) - np.interp(t0 - offset, t_imu, W))
    A = np.column_stack([pred, t1 - t0])
    coef, *_ = np.linalg.lstsq(A, dtheta, rcond=None)
    res = dtheta - A @ coef
    return float(res @ res), coef, res


def _effective_count(res: np.ndarray) -> float:
    """n / (1 + 2 sum of the residual autocorrelation up to its first zero)."""
    r = res - res.mean()
    n = len(r)
    ac = np.correlate(r, r, mode="full")[n - 1:] / (r @ r + 1e-30)
    first_neg = np.argmax(ac[1:] <= 0) + 1 if np.any(ac[1:] <= 0) else n
    tau = 1.0 + 2.0 * ac[1:first_neg].sum()
    return max(n / max(tau, 1.0), 2.0)


def synchronise(t0, t1, dtheta, ok, t_imu, omega_body, axis_body) -> SyncResult:
    """The offset of a video from its roll increments and the log's gyro (module docstring)."""
    t0, t1, dtheta, ok = (np.asarray(a) for a in (t0, t1, dtheta, ok))
    if ok.sum() < 30:
        raise SyncError(f"only {int(ok.sum())} frame pairs could be aligned: too short or too featureless a video")
    W = gyro_roll_integral(t_imu, omega_body, axis_body)
    offsets, ncc = coarse_offsets(t0, t1, dtheta, ok, t_imu, W)
    best = int(np.argmax(ncc))
    rho = float(ncc[best])
    far = np.abs(offsets - offsets[best]) > SEPARATION
    runner = float(ncc[far].max()) if far.any() else -1.0
    h = float(np.median(t1 - t0))
    m = ok
    sse, coef, res = _misfit(offsets[best], t0[m], t1[m], dtheta[m], t_imu, W)
    n_eff = _effective_count(res)
    if rho < MIN_CORRELATION:
        raise SyncError(f"the video's rotation does not match the gyro anywhere in the log (best correlation "
                        f"{rho:.2f} < {MIN_CORRELATION}): the video does not overlap the telemetry, or it has too "
                        f"little rotation; give --video-offset")
    if runner >= MIN_CORRELATION:
        second = float(offsets[far][np.argmax(ncc[far])])
        sse2 = _misfit(second, t0[m], t1[m], dtheta[m], t_imu, W)[0]
        p_value = float(f_dist.sf(sse2 / max(sse, 1e-30), n_eff, n_eff))
        if p_value > SIGNIFICANCE:
            raise SyncError(f"two offsets fit the video almost equally ({offsets[best]:+.3f} s: {rho:.3f}, "
                            f"{second:+.3f} s: {runner:.3f}, p = {p_value:.2g}; a repeated manoeuvre?): "
                            f"give --video-offset")
    fine = minimize_scalar(lambda o: _misfit(o, t0[m], t1[m], dtheta[m], t_imu, W)[0],
                           bounds=(offsets[best] - h, offsets[best] + h), method="bounded",
                           options={"xatol": 1e-6})
    o = float(fine.x)
    sse, coef, res = _misfit(o, t0[m], t1[m], dtheta[m], t_imu, W)
    eps = 1e-4
    J = (_misfit(o + eps, t0[m], t1[m], dtheta[m], t_imu, W)[2] - _misfit(o - eps, t0[m], t1[m], dtheta[m],
                                                                               t_imu, W)[2]) / (2 * eps)
    n = len(res)
    n_eff = _effective_count(res)
    s2 = sse / max(n - 3, 1)
    sigma = float(np.sqrt(s2 / max(J @ J, 1e-30) * n / n_eff))
    return SyncResult(o, sigma, rho, runner, float(coef[0]), int(n))
