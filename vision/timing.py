"""Sub-frame time of a gate passage from the looming of the gate's two pylons.

Geometry (horizontal plane, gate frame): the gate line is the lateral axis ``l``
(positive to the right of the flight direction ``n``), the left pylon stands at
``l = -w/2`` and the right one at ``l = +w/2``.  The camera approaches along ``n``;
its distance to the gate line falls linearly at constant speed,

    d(t) = v (t_c - t),                       (looming model)

and its lateral position within the gate drifts linearly, ``y(t) = y0 + v_l (t - t_c)``
(a crossing at an angle to the gate normal).
A pylon is a vertical line, so the azimuth of any of its pixels in a level frame
(roll and pitch removed) is its bearing from the camera, whatever its height:

    beta_k(t) = atan2(l_k - y(t), d(t)) - psi(t),    l_k = -/+ w/2

with ``psi`` the camera heading relative to ``n``: known from the AHRS when
telemetry is given, otherwise modelled ``psi0 + psi1 (t - t_c)``.  A weighted
Levenberg-Marquardt fit of these bearings over the last frames before the pylons
leave the image gives ``t_c`` (the camera crossing) with its standard deviation,
the lateral offset ``y0`` at the crossing and the speed ``v``.  The fit extrapolates by one or two
frames only: at a passage the pylons leave the image at a range of a few metres.

The separation alone, ``tan(beta_R + psi) - tan(beta_L + psi) = w / d``, starts the
fit: a constant scale error of ``d`` (wrong ``psi``) does not move the zero of the
line ``d(t)``, which is why the extrapolated crossing is robust.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PassageFit:
    t_cross: float  # camera crossing of the gate line [s, telemetry clock]
    sigma_t: float  # its standard deviation [s]
    speed: float  # closing speed along the gate normal [m/s]
    lateral: float  # camera lateral position in the gate, + to the right of the flight direction [m]
    sigma_lateral: float  # [m]
    heading: float  # camera heading relative to the gate normal at t_cross [rad] (psi0)
    rms_residual: float  # bearing residual RMS [rad]
    n_frames: int
    range_last: float  # fitted distance to the gate line at the last frame used [m]


class FitRejected(ValueError):
    """A degenerate passage fit; ``reason`` is a short key for counting (too_few_frames, non_finite_input,
    singular, non_finite_fit, non_positive_speed)."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def bearings_model(params: np.ndarray, t: np.ndarray, width: float, psi: np.ndarray | None) -> np.ndarray:
    """Predicted (beta_L, beta_R) of shape (n, 2) for params [t_c, v, y0, v_l, (psi0, psi1)]."""
    t_c, v, y0, v_l = params[0], params[1], params[2], params[3]
    d = v * (t_c - t)
    y = y0 + v_l * (t - t_c)
    heading = psi if psi is not None else params[4] + params[5] * (t - t_c)
    lk = np.array([-0.5 * width, 0.5 * width])
    return np.arctan2(lk[None, :] - y[:, None], d[:, None]) - heading[:, None]


def _initial(t, beta, width, psi):
    """Start values from the separation: d_i = w / (tan(beta_R + psi) - tan(beta_L + psi)), line fit."""
    if psi is None:  # the mean azimuth of the two pylons over the last frames (circular mean)
        heading = np.full_like(t, -float(np.angle(np.mean(np.exp(1j * beta[-3:])))))
    else:
        heading = psi
    tl, tr = np.tan(beta[:, 0] + heading), np.tan(beta[:, 1] + heading)
    sep = np.clip(tr - tl, 1e-6, None)
    d = width / sep
    w8 = sep**2  # var(d) ~ d^4 var(sep): weight ~ 1/d^2 in the line fit (one factor for the line's leverage)
    a = np.stack([np.ones_like(t), -t], axis=1) * np.sqrt(w8)[:, None]
    coef, *_ = np.linalg.lstsq(a, d * np.sqrt(w8), rcond=None)  # d = c0 - v t  ->  t_c = c0 / v
    v = float(coef[1]) if coef[1] > 1.0 else 50.0
    t_c = float(coef[0] / v) if coef[1] > 1.0 else float(t[-1] + d[-1] / v)
    y = float(np.median(-d * 0.5 * (tl + tr)))  # the midpoint bearing: tan = -y / d
    p = [t_c, v, y, 0.0]
    if psi is None:
        p += [float(heading[0]), 0.0]
    return np.array(p)


def fit_passage(
    t: np.ndarray,
    beta: np.ndarray,
    width: float,
    sigma_beta: np.ndarray | float,
    psi: np.ndarray | None = None,
    iterations: int = 30,
    sigma_common: float = 0.0,
) -> PassageFit:
    """Fit the looming model to bearings ``beta`` (n, 2) = (left, right) pylon [rad] at times ``t`` (n,).

    ``sigma_beta`` is the bearing noise [rad] (per frame or scalar), ``psi`` the camera heading
    relative to the gate normal per frame [rad] when known (AHRS), else it is fitted (2 more parameters).
    ``sigma_common`` [rad]: with ``psi`` known, its error - the AHRS heading's, which turns both bearings of a
    frame alike.  The two residuals of a frame then have the covariance s^2 I + h^2 1 1^T; the fit weighs
    their difference (the gate's subtended angle: the looming, which times the crossing) by 1 / s^2 and their
    sum (the camera's lateral position, and the heading error) by 1 / (s^2 + 2 h^2) (generalised least squares,
    exact for any heading error, slow or fast).  Taken as 0 (exact heading), the heading's frame-to-frame noise
    (~1 deg on a MEMS AHRS, 10 px at 1280 px) was fitted as if it were looming.
    Raises FitRejected (a ValueError with a ``reason``) when there are fewer frames than parameters, a
    non-finite input, or the fit is degenerate: every value of a returned PassageFit is finite.
    """
    t = np.asarray(t, dtype=float)
    beta = np.asarray(beta, dtype=float)
    n_par = 4 if psi is not None else 6
    if len(t) * 2 < n_par + 2 or len(t) < 3:
        raise FitRejected("too_few_frames", f"{len(t)} frames: too few to fit a passage")
    sb = np.broadcast_to(np.asarray(sigma_beta, dtype=float), t.shape)
    finite_in = np.all(np.isfinite(beta)) and np.all(np.isfinite(t)) and np.all(np.isfinite(sb)) and np.all(sb > 0)
    if not finite_in or (psi is not None and not np.all(np.isfinite(psi))):
        raise FitRejected("non_finite_input", "non-finite bearing, time, noise or heading in the passage window")
    if np.ptp(t) <= 0:
        raise FitRejected("too_few_frames", "the passage window spans no time")
    h = float(sigma_common) if psi is not None else 0.0
    if not (np.isfinite(h) and h >= 0):
        raise FitRejected("non_finite_input", "non-finite common bearing error")
    # per frame: the residuals' difference and sum over sqrt 2 (an orthogonal rotation: h = 0 is the plain fit)
    inv_s = np.stack([1.0 / sb, 1.0 / np.sqrt(sb**2 + 2.0 * h**2)], axis=1).ravel()
    with np.errstate(all="ignore"):  # a degenerate window is caught by the checks below, not by warnings
        return _fit(t, beta, width, inv_s, psi, n_par, iterations)


def _pair_rotation(r: np.ndarray) -> np.ndarray:
    """(n, 2) left/right residuals -> (n, 2) their difference and sum over sqrt 2 (orthogonal)."""
    return np.stack([r[:, 0] - r[:, 1], r[:, 0] + r[:, 1]], axis=1) / np.sqrt(2.0)


def _fit(t, beta, width, inv_s, psi, n_par, iterations) -> PassageFit:
    p = _initial(t, beta, width, psi)
    if not np.all(np.isfinite(p)):
        raise FitRejected("non_finite_fit", "no finite start for the passage fit")

    def residual(q):
        diff = np.angle(np.exp(1j * (bearings_model(q, t, width, psi) - beta)))  # wrapped (flying south: +-pi)
        return _pair_rotation(diff).ravel() * inv_s

    lam = 1e-3
    r = residual(p)
    cost = r @ r
    scale = np.array([1e-3, 1e-2, 1e-2, 1e-2, 1e-4, 1e-3])[:n_par]
    jac = None
    for _ in range(iterations):
        jac = np.stack([(residual(p + dp) - r) / dp[k] for k, dp in enumerate(np.diag(scale))], axis=1)
        jtj, jtr = jac.T @ jac, jac.T @ r
        step = np.linalg.solve(jtj + lam * np.diag(np.diag(jtj) + 1e-12), -jtr)
        cand = p + step
        if cand[1] <= 0:
            lam *= 10.0
            continue
        rc = residual(cand)
        cc = rc @ rc
        if np.isfinite(cc) and cc < cost:
            done = cost - cc < 1e-10 * max(cost, 1e-12) or np.all(np.abs(step) < scale * 1e-3)
            p, r, cost, lam = cand, rc, cc, lam * 0.3
            if done:
                break
        else:
            lam *= 10.0
    jac = np.stack([(residual(p + dp) - r) / dp[k] for k, dp in enumerate(np.diag(scale))], axis=1)
    dof = max(r.size - n_par, 1)
    # inflate by the observed misfit, never deflate: the misfit of both channels at the bearing noise s (the
    # common error's spread included) - the weights choose the estimate, the bearings' whole scatter its
    # uncertainty (with the sum channel's misfit left out, sigma_t was 2.8x too small on the evaluation clips:
    # the frames' errors are neither independent nor only the AHRS heading's)
    raw = r / inv_s * np.repeat(inv_s[0::2], 2)
    chi2_red = max(float(raw @ raw) / dof, 1.0)
    try:
        cov = np.linalg.inv(jac.T @ jac) * chi2_red
    except np.linalg.LinAlgError:
        raise FitRejected("singular", "singular passage fit") from None
    if not (np.all(np.isfinite(cov)) and cov[0, 0] > 0 and cov[2, 2] > 0):
        raise FitRejected("singular", "ill-conditioned passage fit")
    if not np.isfinite(cost):
        raise FitRejected("non_finite_fit", "non-finite residual of the passage fit")
    if p[1] <= 0:
        raise FitRejected("non_positive_speed", "the passage fit has no closing speed")
    rms = float(np.sqrt(np.mean((r / inv_s) ** 2)))
    fit = PassageFit(
        t_cross=float(p[0]),
        sigma_t=float(np.sqrt(cov[0, 0])),
        speed=float(p[1]),
        lateral=float(p[2]),
        sigma_lateral=float(np.sqrt(cov[2, 2])),
        heading=float(p[4]) if psi is None else float(np.interp(p[0], t, psi)),
        rms_residual=rms,
        n_frames=len(t),
        range_last=float(p[1] * (p[0] - t[-1])),
    )
    if not all(np.isfinite(v) for v in dataclasses.astuple(fit)):
        raise FitRejected("non_finite_fit", "non-finite value in the passage fit")
    return fit


def lever_arm_correction(
    t_camera: float, lateral_camera: float, speed: float, lever_ned: np.ndarray, normal: np.ndarray
) -> tuple[float, float]:
    """CG crossing time and lateral position from the camera's (the camera is not at the CG).

    ``lever_ned`` is the camera position relative to the CG in NED at the crossing (R_B^NED r_cam),
    ``normal`` the unit flight direction (north, east) of the gate.  The CG lags the camera by
    ``n . lever / v``: t_cg = t_cam + n . lever / v (a camera 0.4 m aft: CG crosses 0.4 / v earlier).
    """
    n = np.asarray(normal, dtype=float)[:2]
    right = np.array([-n[1], n[0]])
    lever = np.asarray(lever_ned, dtype=float)[:2]
    return t_camera + float(n @ lever) / speed, lateral_camera - float(right @ lever)
