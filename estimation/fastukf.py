"""Compiled (numba) versions of the three UKF steps for the 16-state model (and its 18-state form
with the wind, :mod:`estimation.model`; the state size is taken from Q2).

Same maths and signatures as :func:`estimation.ukf.forecast`, :func:`~estimation.ukf.predict_measurements`
and :func:`~estimation.ukf.data_assimilation`, for the sensors of eq. (9) only: a measurement
is given as a tuple of *kinds* instead of Python callables
(``KIND_QUATERNION`` = e (4), ``KIND_TAS`` = |V| (1), ``KIND_HORIZONTAL`` = [x_E, y_E] (2, GPS and
camera), ``KIND_BARO`` = -z_E (1), and beyond eq. (9) ``KIND_BEARING`` = the chart of a pylon's rays (4,
:mod:`estimation.bearing`, with its per-sample parameters)).  :func:`kind_of` maps the ``h`` of a stream to its kind
(None: not one of eq. (9), use the numpy path).

Why: a vectorised numpy step costs ~500 us here, almost all of it numpy call overhead on
arrays of 44 x 16; compiled, a step costs ~20 us of CPU (plus ~10 us of Python dispatch).
numba is an optional accelerator: ``available()`` is False without it and
:mod:`estimation.filters` then uses numpy (``FilterConfig.backend``).  The tests check that runs
of both paths agree to 1e-9.

How: the forecast kernel holds the 44 augmented sigma points as a structure of arrays
(16 x 44) so that RK4 vectorises over them; the measurement kernel uses that the UT is exact
for the linear rows of eq. (9) (quaternion, GPS/camera and baro select a state), so only the
nonlinear rows (TAS, bearings) are evaluated on sigma points, jointly (their cross-covariances
too) - the same numbers as the sigma-point path to round-off.

Square roots: the lower Cholesky factor is computed in the kernel; if it fails the wrapper
falls back to :func:`estimation.linalg.robust_sqrt` (clipped eigenvalues) and the numpy step.
"""

from __future__ import annotations

import math

import numpy as np

from estimation import attitude, bearing, model, ukf
from estimation.fastukf_kernels import AVAILABLE as _NUMBA
from estimation.linalg import robust_sqrt
from estimation.ukf import CUBATURE, SigmaRule, sigma_weights

if _NUMBA:
    from estimation.fastukf_kernels import (
        assimilate_kernel,
        cholesky,
        forecast_P,
        measure_kernel,
        update_kernel,
    )

KIND_QUATERNION, KIND_TAS, KIND_HORIZONTAL, KIND_BARO, KIND_BEARING = 0, 1, 2, 3, 4
KIND_DIM = (4, 1, 2, 1, 4)
_NO_PARAMS = np.zeros((0, bearing.N_PARAMS))
_KINDS = {
    bearing.h_bearing: KIND_BEARING,
    model.h_quaternion: KIND_QUATERNION,
    model.h_tas: KIND_TAS,
    model.h_gps: KIND_HORIZONTAL,
    model.h_camera: KIND_HORIZONTAL,
    model.h_baro: KIND_BARO,
}


def available() -> bool:
    return _NUMBA


def kind_of(h) -> int | None:
    """The kind code of a measurement function of eq. (9), or None."""
    return _KINDS.get(h)


_NO_Q1 = np.zeros((0, 0))


def _sqrt(P: np.ndarray) -> np.ndarray:
    L = np.empty_like(P)
    if cholesky(P, L):
        return L
    return np.ascontiguousarray(robust_sqrt(P))


def _weights(rule: SigmaRule, n: int):
    wm, wc, c = sigma_weights(rule, n)
    return wm, wc, c, rule.kind == "unscented"


class FastUKF:
    """Compiled UKF steps with constant Q1, Q2 and sigma rule; noise scaled per step by scalars.

    ``forecast(x, P, u0, u1, dt, q1_scale, q2_scale)`` propagates with input noise
    ``q1_scale * Q1`` and additive ``q2_scale * Q2``; ``update(x, P, y, R, kinds)`` is the fused
    measurement forecast + data assimilation (quaternion sign aligned), returning
    ``x, P, nu, P_yy, y_hat``; ``measure`` and
    ``assimilate`` are the two halves for the adaptive filters.  Falls back to the numpy
    functions of :mod:`estimation.ukf` when a matrix is not positive definite.
    """

    def __init__(self, Q1, Q2, rule: SigmaRule = CUBATURE, normalize: bool = True):
        if not _NUMBA:
            raise RuntimeError("numba is not installed: use FilterConfig(backend='numpy')")
        self.Q1 = None if Q1 is None or not np.any(Q1) else np.asarray(Q1, float)
        self.SQ1 = _NO_Q1 if self.Q1 is None else np.ascontiguousarray(robust_sqrt(self.Q1))
        self.Q2 = np.zeros((model.N_STATE,) * 2) if Q2 is None else np.ascontiguousarray(Q2, dtype=float)
        n = self.Q2.shape[0]  # 16, or 18 with the wind states
        self.rule, self.normalize = rule, bool(normalize)
        self.wf = _weights(rule, n + self.SQ1.shape[0])
        self.wm = _weights(rule, n)

    def forecast(self, x, P, u0, u1, dt, q1_scale=1.0, q2_scale=1.0):
        wm, wc, c, centre = self.wf
        c1 = math.sqrt(q1_scale)
        x_new, P_new, ok = forecast_P(
            x, P, self.SQ1, c1, self.Q2, float(q2_scale), u0, u1, float(dt), wm, wc, c, centre, self.normalize,
            model.GRAVITY,
        )
        if ok:
            return x_new, P_new
        Q1 = None if self.Q1 is None else q1_scale * self.Q1
        return ukf.forecast(x, P, u0, u1, dt, Q1, q2_scale * self.Q2, self.rule, self.normalize)

    def update(self, x, P, y, R, kinds, params=None):
        wm, wc, c, centre = self.wm
        m = y.shape[0]
        params = _NO_PARAMS if params is None else params
        x_new, P_new, nu, P_yy, y_hat, ok = update_kernel(x, P, y, R, kinds, m, wm, wc, c, centre, self.normalize,
                                                          params)
        if ok:
            return x_new, P_new, nu, P_yy, y_hat
        y_hat, P_yy0, P_xy = self.measure(x, P, kinds, params)
        yy = _align(y, y_hat, kinds)
        x_new, P_new, nu = ukf.data_assimilation(x, P, yy, y_hat, P_yy0 + R, P_xy, self.normalize)
        return x_new, P_new, nu, P_yy0 + R, y_hat

    def measure(self, x, P, kinds, params=None):
        """y_hat, P_yy (without R), P_xy; ``params`` (b, 27): the bearing samples' (kind order)."""
        wm, wc, c, centre = self.wm
        m = int(sum(KIND_DIM[k] for k in kinds))
        S = _sqrt(P) if (KIND_TAS in kinds or KIND_BEARING in kinds) else _NO_Q1
        return measure_kernel(x, P, S, kinds, m, wm, wc, c, centre, _NO_PARAMS if params is None else params)

    def assimilate(self, x, P, y, y_hat, P_yy, P_xy):
        return data_assimilation(x, P, y, y_hat, P_yy, P_xy, self.normalize)


def _align(y, y_hat, kinds):
    o, quat = 0, []
    for k in kinds:
        if k == KIND_QUATERNION:
            quat.append(slice(o, o + 4))
        o += KIND_DIM[k]
    return attitude.align_blocks(y, y_hat, quat)


def forecast(x, P, u_start, u_end, dt, Q1, Q2, rule: SigmaRule = CUBATURE, normalize: bool = True):
    """Compiled :func:`estimation.ukf.forecast` (same arguments and result)."""
    return FastUKF(Q1, Q2, rule, normalize).forecast(
        np.asarray(x, float), np.asarray(P, float), np.asarray(u_start, float), np.asarray(u_end, float), dt
    )


def data_assimilation(x_pred, P_pred, y, y_hat, P_yy, P_xy, normalize: bool = True):
    """Compiled :func:`estimation.ukf.data_assimilation` (P_yy including R)."""
    L = np.empty_like(P_yy)
    if not cholesky(P_yy, L):  # not positive definite: the numpy path has the eigenvalue fallback
        return ukf.data_assimilation(x_pred, P_pred, y, y_hat, P_yy, P_xy, normalize)
    nu = y - y_hat  # eq. (12)
    x, P = assimilate_kernel(x_pred, P_pred, nu, P_yy, P_xy, L, normalize)
    return x, P, nu
