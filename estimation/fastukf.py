"""Compiled (numba) versions of the three UKF steps for the 16-state model (and its 18-state form
with the wind, :mod:`estimation.model`; the state size is taken from Q2).

Same maths and signatures as :func:`estimation.ukf.forecast`,
:func:`~estimation.ukf.predict_measurements` and :func:`~estimation.ukf.data_assimilation`, for the
declared measurement models (:mod:`estimation.measurement_models`): the linear ones (a selection of
states with signs: AHRS quaternion, GPS, camera, baro) from their declaration, the nonlinear ones by name
from :data:`COMPILED` (``"tas"`` = |V| or the airspeed with the wind states, ``"bearing"`` = the chart of
a pylon's rays, :mod:`estimation.bearing`, with its per-sample parameters). :func:`plan` turns the models
of a measurement vector into the kernels' row arrays; a model that is not declared, or whose name has no
kernel, raises ValueError naming it (no numpy fallback).

Why: a vectorised numpy step costs ~500 us here, almost all of it numpy call overhead on
arrays of 44 x 16; compiled, a step costs ~20 us of CPU (plus ~10 us of Python dispatch).
numba is an optional accelerator: ``available()`` is False without it and
:mod:`estimation.filters` then uses numpy (``FilterConfig.backend`` "auto").  The tests check that runs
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
from dataclasses import dataclass

import numpy as np

from estimation import attitude, bearing, model, ukf
from estimation.fastukf_kernels import AVAILABLE as _NUMBA
from estimation.linalg import robust_sqrt
from estimation.measurement_models import MeasurementModel
from estimation.ukf import CUBATURE, SigmaRule, sigma_weights

if _NUMBA:
    from estimation.fastukf_kernels import (
        assimilate_kernel,
        cholesky,
        combine2_kernel,
        forecast_P,
        measure_kernel,
        update_kernel,
    )

# the nonlinear measurement functions with a compiled kernel (fastukf_kernels._nonlinear): name -> code
COMPILED = {"tas": 0, "bearing": 1}
_NO_PARAMS = np.zeros((0, bearing.N_PARAMS))


def available() -> bool:
    return _NUMBA


@dataclass(frozen=True)
class RowPlan:
    """The kernels' view of a measurement vector: per row the state it selects (-1: nonlinear) and its
    sign, the codes of the nonlinear blocks in row order, the first rows of the quaternion blocks, m."""

    sel: np.ndarray
    sgn: np.ndarray
    codes: np.ndarray
    quat: np.ndarray
    m: int


def plan(models, names=None) -> RowPlan:
    """The :class:`RowPlan` of the stacked ``models`` (the streams' declared h, in row order).

    Raises ValueError naming the stream (``names``) for an h that is not a declared model or whose
    nonlinear function has no compiled kernel.
    """
    sel, sgn, codes, quat = [], [], [], []
    for i, h in enumerate(models):
        who = f"stream {names[i]!r}" if names is not None else "a stream"
        if not isinstance(h, MeasurementModel):
            raise ValueError(f"{who}: its h {getattr(h, '__name__', type(h).__name__)!r} is not a declared "
                             f"measurement model (estimation.measurement_models.linear / nonlinear), so the compiled "
                             f"backend cannot run it; declare it, or run with FilterConfig(backend='numpy')")
        if h.quaternion:
            quat.append(len(sel))
        if h.is_linear:
            sel.extend(h.select)
            sgn.extend(h.signs)
            continue
        if h.name not in COMPILED:
            raise ValueError(f"{who}: the nonlinear measurement model {h.name!r} has no compiled kernel "
                             f"(estimation.fastukf.COMPILED: {sorted(COMPILED)}); add one, or run with "
                             f"FilterConfig(backend='numpy')")
        codes.append(COMPILED[h.name])
        sel.extend([-1] * h.dim)
        sgn.extend([1.0] * h.dim)
    return RowPlan(np.array(sel, dtype=np.int64), np.array(sgn, dtype=float), np.array(codes, dtype=np.int64),
                   np.array(quat, dtype=np.int64), len(sel))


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
    ``q1_scale * Q1`` and additive ``q2_scale * Q2``; ``update(x, P, y, R, plan)`` is the fused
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

    def update(self, x, P, y, R, rows: RowPlan, params=None):
        wm, wc, c, centre = self.wm
        params = _NO_PARAMS if params is None else params
        x_new, P_new, nu, P_yy, y_hat, ok = update_kernel(x, P, y, R, rows.sel, rows.sgn, rows.codes, rows.quat,
                                                          rows.m, wm, wc, c, centre, self.normalize, params)
        if ok:
            return x_new, P_new, nu, P_yy, y_hat
        y_hat, P_yy0, P_xy = self.measure(x, P, rows, params)
        yy = attitude.align_blocks(y, y_hat, [slice(o, o + 4) for o in rows.quat])
        x_new, P_new, nu = ukf.data_assimilation(x, P, yy, y_hat, P_yy0 + R, P_xy, self.normalize)
        return x_new, P_new, nu, P_yy0 + R, y_hat

    def measure(self, x, P, rows: RowPlan, params=None):
        """y_hat, P_yy (without R), P_xy; ``params`` (b, 27): the bearing samples' (in order)."""
        wm, wc, c, centre = self.wm
        S = _sqrt(P) if rows.codes.size else _NO_Q1
        return measure_kernel(x, P, S, rows.sel, rows.sgn, rows.codes, rows.m, wm, wc, c, centre,
                              _NO_PARAMS if params is None else params)

    def assimilate(self, x, P, y, y_hat, P_yy, P_xy):
        return data_assimilation(x, P, y, y_hat, P_yy, P_xy, self.normalize)

    @staticmethod
    def combine(xa, xb, Pa, Pb, w):
        """Compiled :func:`estimation.imm.imm_combine` of two models (the IMM's combined estimate)."""
        return combine2_kernel(xa, xb, Pa, Pb, float(w[0]), float(w[1]))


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
