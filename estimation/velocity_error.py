"""The IMU's bounded velocity error as three states (robust profile): dv = [dv_N, dv_E, dv_D] [m/s].

Physics (pipeline.io.sensor_specs, module doc; docs/estimation.md, "The velocity error as states"): the
accelerometer's unmodelled scale and cross-axis error S times the specific force, integrated over a
manoeuvre, is S times the velocity *change*: a bounded velocity error that the next turn back takes away,
a first-order Gauss-Markov process per NED axis of standard deviation ``sigma`` = 2 s V and correlation
time ``tau`` = the manoeuvre time:

    d(dv)/dt = -dv / tau + w,   E[w w^T] = q I,  q = 2 sigma^2 / tau       (white driving noise)
    d(p)/dt  = R_B^NED [u v w] + dv                                         (eq. 7 rows 8-10, + dv)

Exact discretisation over a step of dt (either sign) per axis, phi = exp(-|dt| / tau), s = sign(dt),
r = |dt| / tau:

    dv <- phi dv + w_v,       p <- p + s tau (1 - phi) dv + w_p
    var(w_v) = sigma^2 (1 - phi^2),  cov(w_p, w_v) = s 2 sigma^2 tau (1 - phi)^2 / 2,
    var(w_p) = 2 sigma^2 tau^2 f(r),  f(r) = r - 2 (1 - phi) + (1 - phi^2) / 2   (= r^3 / 3 for small r)

Backward in time (the smoother's backward filter, dt < 0) the stationary process has the same statistics
and the position integral changes sign, hence s.

Why applied after the UKF forecast and not inside RK4: the UKF forecast gives dv a zero derivative and no
Q2 (like the biases of eq. 8), then :func:`propagate_inplace` applies the linear map above to the mean and
the covariance, exactly.  The split is exact, not an approximation: the kinematic flow (eq. 7) depends
neither on p nor on dv, and the linear flow moves only p and dv, so the two flows commute; and a linear
map commutes with the unscented transform's moments.  So the dynamics of eq. (7) stay written once
(estimation.model.derivative_terms), and this linear block is written once here, for both backends
(:func:`propagate_inplace` is compiled into the kernels of estimation.fastpass_kernels and run by the
numpy engines as it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from estimation.model import POS, VERR, kernel_too

_P0, _V0 = POS.start, VERR.start  # first position and first velocity-error row (numba reads them as constants)
SERIES_BELOW = 1e-3  # r = |dt| / tau below which f(r) is its series: the closed form cancels to ~eps / r^2


@dataclass(frozen=True)
class VelocityError:
    """First-order Gauss-Markov velocity error: ``sigma`` [m/s] per NED axis (stationary), ``tau`` [s]."""

    sigma: float
    tau: float

    def __post_init__(self):
        for name in ("sigma", "tau"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"velocity error {name} must be a positive number, got {v!r}")

    @property
    def variance(self) -> float:
        return float(self.sigma) ** 2

    def constants(self) -> np.ndarray:
        """[tau, sigma^2]: what the compiled kernels read (an empty array there: no velocity error)."""
        return np.array([float(self.tau), self.variance])


NONE = np.zeros(0)  # the kernels' "no velocity-error states"


@kernel_too
def step_terms(dt, tau, var):
    """(phi, a, q_pp, q_pv, q_vv) of one step of dt s (module docstring): dv <- phi dv, p <- p + a dv, and the
    driving noise's variances per axis."""
    r = abs(dt) / tau
    s = 1.0 if dt >= 0.0 else -1.0
    phi = math.exp(-r)
    one_m = -math.expm1(-r)  # 1 - phi, without cancellation
    if r < SERIES_BELOW:
        f = r * r * r * (1.0 / 3.0 - r * (0.25 - r * 7.0 / 60.0))
    else:
        f = r - 2.0 * one_m + 0.5 * one_m * (2.0 - one_m)
    return phi, s * tau * one_m, 2.0 * var * tau * tau * f, s * var * tau * one_m * one_m, var * one_m * (2.0 - one_m)


@kernel_too
def propagate_inplace(x, P, dt, tau, var):
    """x <- F x, P <- F P F^T + Q_d over a step of dt s, in place (module docstring): per axis the pair
    (position i, velocity error i); the other states are untouched."""
    phi, a, qpp, qpv, qvv = step_terms(dt, tau, var)
    for i in range(3):
        p, v = _P0 + i, _V0 + i
        x[p] += a * x[v]
        x[v] *= phi
        P[p, :] += a * P[v, :]
        P[v, :] *= phi
        P[:, p] += a * P[:, v]
        P[:, v] *= phi
        P[p, p] += qpp
        P[p, v] += qpv
        P[v, p] += qpv
        P[v, v] += qvv


def propagate(x: np.ndarray, P: np.ndarray, dt: float, ve: VelocityError):
    """:func:`propagate_inplace` on copies (the numpy engines' forecast)."""
    x, P = np.array(x, dtype=float), np.array(P, dtype=float)
    propagate_inplace(x, P, float(dt), float(ve.tau), ve.variance)
    return x, P


def transition_columns(C: np.ndarray, dt: float, ve: VelocityError) -> np.ndarray:
    """C F^T in place (C (n, n): a cross-covariance cov(x_k, x_{k+1}) whose second argument goes through the
    step's linear map; the URTS pass)."""
    phi, a = step_terms(float(dt), float(ve.tau), ve.variance)[:2]
    for i in range(3):
        p, v = _P0 + i, _V0 + i
        C[:, p] += a * C[:, v]
        C[:, v] *= phi
    return C


def position_variance(t, ve: VelocityError):
    """Dead-reckoned position variance per axis [m^2] after t s from a known position and a stationary velocity
    error (var sigma^2): 2 sigma^2 tau^2 (t / tau - 1 + exp(-t / tau)), the integrated Gauss-Markov error (what
    the states give step by step, at any logger rate)."""
    r = np.abs(np.asarray(t, dtype=float)) / ve.tau
    return 2.0 * ve.variance * ve.tau**2 * (r - 1.0 + np.exp(-r))
