"""The filter steps eq. (10)-(11) behind one small interface, numpy or compiled.

:class:`NumpySteps` calls :mod:`estimation.ukf`; :class:`NumbaSteps` calls the kernels of
:mod:`estimation.fastukf` (same maths, agreement to ~1e-12 is tested) on the declared measurement models
(:mod:`estimation.measurement_models`); ``check(streams)`` refuses, before a run, a stream whose model
the backend cannot run (numba: undeclared, or no compiled kernel). The run loop
(:mod:`estimation.filters`) holds one of them; Q1 and Q2 are fixed, each step scales them by scalars
(partial steps).

    forecast(x, P, u0, u1, dt, q1_scale, q2_scale) -> x, P
    measure(x, P, vec) -> y (quaternion sign aligned), y_hat, P_yy (without R), P_xy
    assimilate(x, P, y, y_hat, P_yy, P_xy) -> x, P, nu
    update(x, P, vec, R) -> x, P, nu, P_yy, y_hat          (measure + assimilate)
    combine(xa, xb, Pa, Pb, w) -> x, P                      (the IMM's two-model combination)
"""

from __future__ import annotations

import numpy as np

from estimation import attitude, fastukf, imm, model, ukf


class NumpySteps:
    compiled = False  # engines step runs of rows in numba on the compiled backend only (estimation.fastpass_kernels)

    def __init__(self, Q1, Q2, rule: ukf.SigmaRule = ukf.CUBATURE, normalize: bool = True):
        self.Q1 = None if Q1 is None or not np.any(Q1) else np.asarray(Q1, dtype=float)
        self.Q2 = np.zeros((model.N_STATE,) * 2) if Q2 is None else np.asarray(Q2, dtype=float)
        self.rule, self.normalize = rule, normalize

    def check(self, streams):
        """Nothing to refuse: numpy evaluates any vectorised h."""

    def forecast(self, x, P, u0, u1, dt, q1_scale=1.0, q2_scale=1.0):
        Q1 = None if self.Q1 is None else q1_scale * self.Q1
        return ukf.forecast(x, P, u0, u1, dt, Q1, q2_scale * self.Q2, self.rule, self.normalize)

    def measure(self, x, P, vec):
        y_hat, P_yy0, P_xy = ukf.predict_measurements(x, P, vec.hs, self.rule)
        return attitude.align_blocks(vec.y, y_hat, vec.quat_slices), y_hat, P_yy0, P_xy

    def assimilate(self, x, P, y, y_hat, P_yy, P_xy):
        return ukf.data_assimilation(x, P, y, y_hat, P_yy, P_xy, self.normalize)

    def combine(self, xa, xb, Pa, Pb, w):
        """The moment-matched mixture w[0] N(xa, Pa) + w[1] N(xb, Pb) (the IMM's combined estimate)."""
        return imm.imm_combine(np.stack([xa, xb]), np.stack([Pa, Pb]), w)

    def update(self, x, P, vec, R):
        y, y_hat, P_yy0, P_xy = self.measure(x, P, vec)
        P_yy = P_yy0 + R
        x, P, nu = self.assimilate(x, P, y, y_hat, P_yy, P_xy)
        return x, P, nu, P_yy, y_hat


class NumbaSteps(NumpySteps):
    compiled = True

    def __init__(self, Q1, Q2, rule: ukf.SigmaRule = ukf.CUBATURE, normalize: bool = True):
        super().__init__(Q1, Q2, rule, normalize)
        self.fast = fastukf.FastUKF(self.Q1, self.Q2, rule, normalize)
        self.plans = {}  # the kernels' row plan per combination of models

    def check(self, streams):
        """ValueError naming the first stream whose h the kernels cannot run (fastukf.plan)."""
        for s in streams:
            fastukf.plan((s.h,), (s.name,))

    def _plan(self, vec):
        rows = self.plans.get(vec.models)
        if rows is None:
            rows = self.plans[vec.models] = fastukf.plan(vec.models, vec.names)
        return rows

    def forecast(self, x, P, u0, u1, dt, q1_scale=1.0, q2_scale=1.0):
        return self.fast.forecast(x, P, u0, u1, dt, q1_scale, q2_scale)

    def measure(self, x, P, vec):
        y_hat, P_yy0, P_xy = self.fast.measure(x, P, self._plan(vec), vec.params)
        return attitude.align_blocks(vec.y, y_hat, vec.quat_slices), y_hat, P_yy0, P_xy

    def assimilate(self, x, P, y, y_hat, P_yy, P_xy):
        return self.fast.assimilate(x, P, y, y_hat, P_yy, P_xy)

    def combine(self, xa, xb, Pa, Pb, w):
        return self.fast.combine(xa, xb, Pa, Pb, w)

    def update(self, x, P, vec, R):
        return self.fast.update(x, P, vec.y, R, self._plan(vec), vec.params)


def make_steps(backend: str, Q1, Q2, rule: ukf.SigmaRule = ukf.CUBATURE, normalize: bool = True):
    """``backend`` = "numpy", "numba" or "auto" (numba when installed)."""
    if backend == "auto":
        backend = "numba" if fastukf.available() else "numpy"
    if backend == "numba":
        return NumbaSteps(Q1, Q2, rule, normalize)
    if backend == "numpy":
        return NumpySteps(Q1, Q2, rule, normalize)
    raise ValueError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
