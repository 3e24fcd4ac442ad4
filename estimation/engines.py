"""The three filters as stepping objects: UKF (Filter 1), AUKF-CS (Filter 2), IMM (Filter 3).

:func:`make_engine` builds one; :func:`estimation.run.run_filter` drives it over a
:class:`estimation.grid.TimeGrid`.  The maths of each step lives in :mod:`estimation.ukf`
(through :mod:`estimation.steps`), :mod:`estimation.adaptive` and :mod:`estimation.imm`.
"""

from __future__ import annotations

import numpy as np

from estimation import adaptive, imm
from estimation.measurements import MeasurementVector
from estimation.ukf import align_quaternion_sign

VARIANTS = ("ukf", "aukf", "imm")


class _UKFEngine:
    """Filter 1: the UKF.  ``steps`` computes eq. (10)-(11) (numpy or compiled, same maths)."""

    def __init__(self, x0, P0, cfg, steps):
        self.x, self.P, self.cfg, self.steps = x0.copy(), P0.copy(), cfg, steps

    def state(self):
        return self.x, self.P

    def forecast(self, u0, u1, dt, q1_scale, q2_scale):  # eq. (10), state part
        self.x, self.P = self.steps.forecast(self.x, self.P, u0, u1, dt, q1_scale, q2_scale)

    def assimilate(self, t, batch: MeasurementVector):
        """Returns (nu, P_yy, R) of the stacked vector."""
        self.x, self.P, nu, P_yy, _ = self.steps.update(self.x, self.P, batch, batch.R)  # eq. (10)-(11)
        return nu, P_yy, batch.R


class _AUKFEngine(_UKFEngine):
    """Filter 2: AUKF-CS, eq. (13)-(14) on the adaptive stream's block of R at its epochs."""

    def __init__(self, x0, P0, cfg, steps):
        super().__init__(x0, P0, cfg, steps)
        self.window = adaptive.ScaleWindow(cfg.aukf_window)
        self.s_k, self.s_k_time = [], []

    def assimilate(self, t, batch):
        sl = batch.adaptive_slice
        if sl is None:
            return super().assimilate(t, batch)
        y, y_hat, P_yy0, P_xy = self.steps.measure(self.x, self.P, batch)
        s_k = self.window.s_k(y[sl] - y_hat[sl])  # eq. (13) on the innovation eq. (12)
        R = batch.R.copy()
        R[sl, sl] = adaptive.scaled_covariance(R[sl, sl], s_k)  # eq. (14), GPS block only
        P_yy = P_yy0 + R
        self.x, self.P, nu = self.steps.assimilate(self.x, self.P, y, y_hat, P_yy, P_xy)  # eq. (11)
        self.s_k.append(s_k)
        self.s_k_time.append(t)
        return nu, P_yy, R


class _IMMEngine(_UKFEngine):
    """Filter 3: IMM with two model-matched UKFs; the cycle is one adaptive-stream (GPS) epoch."""

    def __init__(self, x0, P0, cfg, steps):
        super().__init__(x0, P0, cfg, steps)
        self.Pi = np.asarray(cfg.imm_transition, dtype=float)
        self.mu = np.asarray(cfg.imm_prior, dtype=float)
        if self.Pi.shape != (2, 2) or self.mu.shape != (2,):
            raise ValueError("IMM needs a (2, 2) transition matrix and a (2,) prior")
        self.scales = np.array([1.0, cfg.imm_gps_scale])
        xs = np.stack([x0, x0])
        Ps = np.stack([P0, P0])
        self.xs, self.Ps, self.c = imm.imm_mix(xs, Ps, self.mu, self.Pi)  # start of the first cycle

    def state(self):
        return imm.imm_combine(self.xs, self.Ps, self.c)

    def forecast(self, u0, u1, dt, q1_scale, q2_scale):  # both model-matched filters, eq. (10)
        for j in range(2):
            self.xs[j], self.Ps[j] = self.steps.forecast(self.xs[j], self.Ps[j], u0, u1, dt, q1_scale, q2_scale)

    def assimilate(self, t, batch):
        sl = batch.adaptive_slice
        y_hats, P_yys, Rs, log_lik = [], [], [], []
        for j in range(2):
            if sl is None:  # between GPS epochs both filters assimilate alike
                self.xs[j], self.Ps[j], _, P_yy, y_hat = self.steps.update(self.xs[j], self.Ps[j], batch, batch.R)
                y_hats.append(y_hat)
                P_yys.append(P_yy)
                Rs.append(batch.R)
                continue
            R = batch.R.copy()
            R[sl, sl] *= self.scales[j]  # model 2: GPS variances x100
            y, y_hat, P_yy0, P_xy = self.steps.measure(self.xs[j], self.Ps[j], batch)
            P_yy = P_yy0 + R
            # Bar-Shalom step 3: likelihood of the GPS part of the innovation
            log_lik.append(imm.gaussian_log_likelihood(y[sl] - y_hat[sl], P_yy[sl, sl]))
            self.xs[j], self.Ps[j], _ = self.steps.assimilate(self.xs[j], self.Ps[j], y, y_hat, P_yy, P_xy)
            y_hats.append(y_hat)
            P_yys.append(P_yy)
            Rs.append(R)
        w = self.c
        y = align_quaternion_sign(batch.y, y_hats[int(np.argmax(w))], batch.quat_slices)
        if batch.quat_slices:
            y_hats = [align_quaternion_sign(yh, y, batch.quat_slices) for yh in y_hats]
        # moments of the two-component mixture of predictions (the IMM's combined innovation)
        y_hat_c = w[0] * y_hats[0] + w[1] * y_hats[1]
        d = y_hats[0] - y_hats[1]
        S = w[0] * P_yys[0] + w[1] * P_yys[1] + (w[0] * w[1]) * np.outer(d, d)
        R = w[0] * Rs[0] + w[1] * Rs[1]
        if sl is not None:
            self.mu = imm.imm_update_probabilities(self.c, np.array(log_lik))  # step 4
            self.xs, self.Ps, self.c = imm.imm_mix(self.xs, self.Ps, self.mu, self.Pi)  # step 1 of next cycle
        return y - y_hat_c, S, R


_ENGINES = {"ukf": _UKFEngine, "aukf": _AUKFEngine, "imm": _IMMEngine}


def make_engine(variant: str, x0, P0, cfg, steps):
    """The filter of ``variant`` as a stepping object (what :func:`run_filter` drives).

    Interface: ``forecast(u_start, u_end, dt, q1_scale, q2_scale)`` (:meth:`TimeGrid.step` gives
    the arguments), ``assimilate(t, vec) -> (nu, P_yy, R)`` for a MeasurementVector,
    ``state() -> (x, P)`` (IMM: the combined estimate), and the variant's signals
    (``mu`` for the IMM, ``s_k``/``s_k_time`` lists for the AUKF-CS).  ``steps`` from
    :func:`estimation.steps.make_steps`; ``cfg`` an :class:`estimation.run.FilterConfig`.
    """
    if variant not in _ENGINES:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    return _ENGINES[variant](np.asarray(x0, dtype=float), np.ascontiguousarray(P0, dtype=float), cfg, steps)
