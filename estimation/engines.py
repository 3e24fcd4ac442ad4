"""The three filters as stepping objects: UKF (Filter 1), AUKF-CS (Filter 2), IMM (Filter 3).

:func:`make_engine` builds one; :func:`estimation.run.run_filter` drives it over a
:class:`estimation.grid.TimeGrid`.  The maths of each step lives in :mod:`estimation.ukf`
(through :mod:`estimation.steps`), :mod:`estimation.adaptive` and :mod:`estimation.imm`.
"""

from __future__ import annotations

import numpy as np

from estimation import adaptive, attitude, fastpass_kernels, gps_offset, gps_rollback, imm, model, velocity_error
from estimation.gating import accepted_samples, block_nis, rows_of
from estimation.gps_monitor import make_window
from estimation.gps_offset import GpsOffset
from estimation.linalg import gaussian_log_likelihood
from estimation.measurements import MeasurementVector

if fastpass_kernels.AVAILABLE:
    from estimation.fastpass_kernels import imm_rows, single_rows

VARIANTS = ("ukf", "aukf", "imm")


def _assimilate_kept(steps, x, P, y, y_hat, P_yy, P_xy, slices, keep):
    """Eq. (11) with the samples that passed the gate only (all: the whole vector; none: no update)."""
    if keep.all():
        return steps.assimilate(x, P, y, y_hat, P_yy, P_xy)[:2]
    if not keep.any():
        return x, P
    r = rows_of(slices, keep)
    return steps.assimilate(x, P, y[r], y_hat[r], P_yy[np.ix_(r, r)], P_xy[:, r])[:2]


def _gated(P_yy, batch):
    """The innovation covariance the gate tests against: P_yy with each sample's R_gate in place of its R
    (MeasurementStream.R_gate; the same P_yy where no stream has one)."""
    return P_yy if batch.R_gate is None else P_yy + (batch.R_gate - batch.R)


def _sequential(window, t, nu, S, batch, keep) -> bool:
    """The GPS consistency window (estimation.gps_monitor) on a GPS sample that passed the gate.

    Sets its ``keep`` to False when the window's mean innovation is inconsistent; returns True then.
    """
    sl = batch.adaptive_slice
    if window is None or sl is None:
        return False
    i = batch.adaptive_index
    if window.accept(t, nu[sl], S[sl, sl], bool(keep[i])) or not keep[i]:
        return False
    keep[i] = False
    return True


def _pulled(window, t, x, P_xy, P_yy, nu, batch, keep, flagged):
    """The GPS fixes' corrections for the rollback (estimation.gps_rollback): an accepted fix is recorded
    (``x`` its prior state); at an alarm of the test (``flagged`` and the window inconsistent) returns the
    window's corrections (d, F) to undo, else None."""
    sl = batch.adaptive_slice
    if window is None or sl is None:
        return None
    if flagged:
        if not window.inconsistent:
            return None
        window.dead_reckon()  # GPS no longer trusted: the next fix is re-acquisition
        return window.rollback.take(t)
    if keep[batch.adaptive_index]:
        window.rollback.record(t, x, P_xy, P_yy, nu, sl)
    return None


class _UKFEngine:
    """Filter 1: the UKF.  ``steps`` computes eq. (10)-(11) (numpy or compiled, same maths).

    With ``cfg.gate_sigma`` set, every sample is gated before it is assimilated
    (:mod:`estimation.gating`); ``assimilate`` returns which samples passed.
    """

    # the variant's signals the pass records (estimation.filter_pass): output name -> attribute, per row before
    # the row's data (PRE) and after it (ROW); end_signals() at the end of the pass
    PRE_SIGNALS: dict = {}
    ROW_SIGNALS: dict = {}

    def __init__(self, x0, P0, cfg, steps):
        self.x, self.P, self.cfg, self.steps = x0.copy(), P0.copy(), cfg, steps
        self.gps_test = make_window(cfg)  # sequential GPS test (robust profile); None: off
        self.verr = _velocity_error(cfg, x0.shape[0])  # the velocity-error states (robust profile); None: none

    def end_signals(self) -> dict:
        return {}

    def state(self):
        return self.x, self.P

    def forecast(self, u0, u1, dt, q1_scale, q2_scale):  # eq. (10), state part
        self.x, self.P = self.steps.forecast(self.x, self.P, u0, u1, dt, q1_scale, q2_scale)
        if self.verr is not None:  # the velocity error's exact linear step (estimation.velocity_error)
            velocity_error.propagate_inplace(self.x, self.P, float(dt), float(self.verr.tau), self.verr.variance)

    def run_rows(self, p, r, r_end, d, ci):
        """Rows r, r + d, ... in one compiled call up to the next row for Python (estimation.fastpass_kernels,
        ``p``: estimation.filter_pass._Pass) or a full chunk: (status, next row, chunk fill)."""
        st, r, ci, self.x, self.P = single_rows(
            r, r_end, d, r != p.first, np.ascontiguousarray(self.x), np.ascontiguousarray(self.P), *p.grid,
            *_kernel_consts(self.steps), *p.pack, p.python_row, *p.outputs, p.want_pred, *p.chunk, ci, *p.records)
        return st, r, ci

    def _update(self, t, x, P, batch, R):
        """Measure, gate, assimilate the kept samples: (x, P, nu, P_yy, y_hat, keep)."""
        if self.cfg.gate_sigma is None:  # the paper's filter: one fused step
            x, P, nu, P_yy, y_hat = self.steps.update(x, P, batch, R)  # eq. (10)-(11)
            return x, P, nu, P_yy, y_hat, np.ones(len(batch.slices), dtype=bool)
        y, y_hat, P_yy0, P_xy = self.steps.measure(x, P, batch)  # eq. (10), measurement part
        P_yy = P_yy0 + R
        nu = y - y_hat  # eq. (12)
        keep = accepted_samples(nu, _gated(P_yy, batch), batch.slices, batch.quat_slices, self.cfg.gate_sigma,
                                batch.names, self.cfg.gate_exempt)
        flagged = _sequential(self.gps_test, t, nu, P_yy, batch, keep)
        pulled = _pulled(self.gps_test, t, x, P_xy, P_yy, nu, batch, keep, flagged)
        x, P = _assimilate_kept(self.steps, x, P, y, y_hat, P_yy, P_xy, batch.slices, keep)  # eq. (11)
        if pulled is not None:  # the alarm: what the window's fixes pulled in, undone
            x, P = gps_rollback.undo(x, P, *pulled)
        return x, P, nu, P_yy, y_hat, keep

    def assimilate(self, t, batch: MeasurementVector):
        """Returns (nu, P_yy, R, accepted) of the stacked vector (accepted: per sample, passed the gate)."""
        self.x, self.P, nu, P_yy, _, keep = self._update(t, self.x, self.P, batch, batch.R)
        return nu, P_yy, batch.R, keep


class _AUKFEngine(_UKFEngine):
    """Filter 2: AUKF-CS, eq. (13)-(14) on the adaptive stream's block of R at its epochs."""

    def __init__(self, x0, P0, cfg, steps):
        super().__init__(x0, P0, cfg, steps)
        self.window = adaptive.ScaleWindow(cfg.aukf_window)
        self.s_k, self.s_k_time = [], []

    def end_signals(self) -> dict:
        """s_k at the adaptive stream's epochs, in ascending time (a backward pass records them in reverse)."""
        o = np.argsort(self.s_k_time, kind="stable")
        return {"s_k": np.asarray(self.s_k, dtype=float)[o], "s_k_time": np.asarray(self.s_k_time, dtype=float)[o]}

    def assimilate(self, t, batch):
        sl = batch.adaptive_slice
        if sl is None:
            return super().assimilate(t, batch)
        y, y_hat, P_yy0, P_xy = self.steps.measure(self.x, self.P, batch)
        nu = y - y_hat  # eq. (12)
        # the gate tests each sensor against its nominal R; a rejected GPS sample enters no window
        keep = accepted_samples(nu, _gated(P_yy0 + batch.R, batch), batch.slices, batch.quat_slices,
                                self.cfg.gate_sigma, batch.names, self.cfg.gate_exempt)
        flagged = _sequential(self.gps_test, t, nu, P_yy0 + batch.R, batch, keep)  # against the nominal R, as the gate
        R = batch.R.copy()
        if keep[batch.adaptive_index]:
            s_k = self.window.s_k(nu[sl])  # eq. (13) on the innovation eq. (12)
            R[sl, sl] = adaptive.scaled_covariance(R[sl, sl], s_k)  # eq. (14), GPS block only
            self.s_k.append(s_k)
            self.s_k_time.append(t)
        P_yy = P_yy0 + R
        pulled = _pulled(self.gps_test, t, self.x, P_xy, P_yy, nu, batch, keep, flagged)
        self.x, self.P = _assimilate_kept(self.steps, self.x, self.P, y, y_hat, P_yy, P_xy, batch.slices, keep)
        if pulled is not None:
            self.x, self.P = gps_rollback.undo(self.x, self.P, *pulled)
        return nu, P_yy, R, keep


class _IMMEngine(_UKFEngine):
    """Filter 3: IMM with two model-matched UKFs; the cycle is one adaptive-stream (GPS) epoch."""

    PRE_SIGNALS = {"c": "c"}  # predicted model probabilities before the row's data (the smoother's c^b)
    ROW_SIGNALS = {"model_prob": "mu"}  # posterior model probabilities of the last GPS epoch

    def end_signals(self) -> dict:
        return {"gps_offset_end": self.offset_estimate()}

    def __init__(self, x0, P0, cfg, steps):
        super().__init__(x0, P0, cfg, steps)
        self.Pi = np.asarray(cfg.imm_transition, dtype=float)
        self.mu = np.asarray(cfg.imm_prior, dtype=float)
        if self.Pi.shape != (2, 2) or self.mu.shape != (2,):
            raise ValueError("IMM needs a (2, 2) transition matrix and a (2,) prior")
        self.scales = np.array([1.0, cfg.imm_gps_scale])
        self.n = x0.shape[0]
        self.offset = None if cfg.gps_offset is None else GpsOffset(*cfg.gps_offset)
        if self.offset is None:
            self.steps_j = (steps, steps)
            xs, Ps = np.stack([x0, x0]), np.stack([P0, P0])
            self.xs, self.Ps, self.c = imm.imm_mix(xs, Ps, self.mu, self.Pi)  # start of the first cycle
        else:  # model 2 carries the GPS offset (estimation.gps_offset): its own steps on n + 2 states
            if self.n not in (model.N_STATE_WIND, model.N_STATE_VERR):
                raise ValueError(f"GPS offset states need the {model.N_STATE_WIND}-state model (with the wind), "
                                 f"got {self.n} states")
            Q2 = np.zeros((self.n + 2,) * 2)
            Q2[: self.n, : self.n] = steps.Q2  # no Q2 on b: gps_offset.propagate adds its noise
            self.steps_j = (steps, type(steps)(steps.Q1, Q2, steps.rule, steps.normalize))
            xa, Pa = gps_offset.prior(x0, P0, self.offset, cfg.gps_offset_prior)
            self.xs, self.Ps, self.c = imm.imm_mix_offset([x0, xa], [P0, Pa], self.mu, self.Pi, self.offset,
                                                                 steps.combine)
        self.log_lik = None  # (2,) model log-likelihoods of the data since the last mixing

    def offset_estimate(self):
        """Model 2's GPS offset (mean (2,), covariance (2, 2)), or None without offset states."""
        if self.offset is None:
            return None
        return self.xs[1][model.OFFSET].copy(), self.Ps[1][model.OFFSET, model.OFFSET].copy()

    _combined = (None, None)  # (the arrays it was combined from, the combined (x, P))

    def state(self):
        """The combined estimate (Bar-Shalom step 5), computed once per change of the models' estimates (the
        arrays are replaced, never changed in place, so their identity says whether they changed)."""
        of = (self.xs[0], self.xs[1], self.Ps[0], self.Ps[1], self.c)
        if self._combined[0] is None or any(a is not b for a, b in zip(of, self._combined[0], strict=True)):
            n = self.n
            x, P = self.steps.combine(self.xs[0], self.xs[1][:n], self.Ps[0], self.Ps[1][:n, :n], self.c)
            self._combined = (of, (x, P))
        return self._combined[1]

    def forecast(self, u0, u1, dt, q1_scale, q2_scale):  # both model-matched filters, eq. (10)
        for j in range(2):
            self.xs[j], self.Ps[j] = self.steps_j[j].forecast(self.xs[j], self.Ps[j], u0, u1, dt, q1_scale, q2_scale)
            if self.verr is not None:  # both models carry it (model 2's offset comes after it)
                velocity_error.propagate_inplace(self.xs[j], self.Ps[j], float(dt), float(self.verr.tau),
                                                 self.verr.variance)
        if self.offset is not None:
            self.xs[1], self.Ps[1] = gps_offset.propagate(self.xs[1], self.Ps[1], dt, self.offset)

    def run_rows(self, p, r, r_end, d, ci):
        """Both models over rows r, r + d, ... in one compiled call (estimation.fastpass_kernels.imm_rows), up to
        the next row for Python (an adaptive-stream epoch: evidence, mixing) or a full chunk."""
        fa, fb = _kernel_consts(self.steps_j[0]), _kernel_consts(self.steps_j[1])
        ll = np.zeros(2) if self.log_lik is None else np.array(self.log_lik, dtype=float)
        tau, var = (1.0, 0.0) if self.offset is None else (float(self.offset.tau), self.offset.variance)
        c = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        st, r, ci, x1, P1, x2, P2, ll, has_ll = imm_rows(
            r, r_end, d, r != p.first, c(self.xs[0]), c(self.Ps[0]), c(self.xs[1]), c(self.Ps[1]), c(self.c),
            c(self.mu), ll, self.log_lik is not None, self.cfg.imm_evidence == "all", self.offset is not None, tau,
            var, *p.grid, fa[0], fa[1], fb[1], *fa[2:5], *fb[2:5], fa[5], *fa[6:9], *fb[6:9], fa[9], fa[10], fa[11],
            *p.pack, p.python_row, *p.outputs, p.pre["c"], p.post["model_prob"], p.want_pred, *p.chunk, ci,
            *p.records)
        self.xs[0], self.Ps[0], self.xs[1], self.Ps[1] = x1, P1, x2, P2
        self.log_lik = ll if has_ll else None
        return st, r, ci

    def _measure(self, j, batch, R):
        y, y_hat, P_yy0, P_xy = self.steps_j[j].measure(self.xs[j], self.Ps[j], batch)  # eq. (10)
        if j == 1 and self.offset is not None and batch.adaptive_slice is not None:  # model 2: h = p + b
            y_hat, P_yy0, P_xy = gps_offset.add_offset(self.xs[1], self.Ps[1], y_hat, P_yy0, P_xy,
                                                       batch.adaptive_slice)
        return y, y_hat, P_yy0 + R, P_xy

    def assimilate(self, t, batch):
        sl = batch.adaptive_slice
        cfg = self.cfg
        Rs, pulled = [], None
        for j in range(2):
            R = batch.R
            if sl is not None:
                R = batch.R.copy()
                R[sl, sl] *= self.scales[j]  # model 2: GPS variances x100 (or the jamming budget)
            Rs.append(R)
        if sl is None and cfg.gate_sigma is None and cfg.imm_evidence == "gps" and self.offset is None:
            # the paper's filter between GPS epochs: both models assimilate alike, no model evidence
            y_hats, P_yys = [], []
            for j in range(2):
                self.xs[j], self.Ps[j], _, P_yy, y_hat = self.steps.update(self.xs[j], self.Ps[j], batch, batch.R)
                y_hats.append(y_hat)
                P_yys.append(P_yy)
            keep_any = np.ones(len(batch.slices), dtype=bool)
        else:
            meas = [self._measure(j, batch, Rs[j]) for j in range(2)]
            keeps = [accepted_samples(y - y_hat, _gated(P_yy, batch), batch.slices, batch.quat_slices, cfg.gate_sigma,
                                      batch.names, cfg.gate_exempt)
                     for y, y_hat, P_yy, _ in meas]
            # model 1 (GPS good) also runs the sequential GPS test; model 2 (jammed) is the alternative it flags
            y0, y_hat0, P_yy_0, P_xy_0 = meas[0]
            flagged = _sequential(self.gps_test, t, y0 - y_hat0, P_yy_0, batch, keeps[0])
            pulled = _pulled(self.gps_test, t, self.xs[0], P_xy_0, P_yy_0, y0 - y_hat0, batch, keeps[0], flagged)
            keep_any = keeps[0] | keeps[1]  # a sample every model rejects is an outlier: no evidence either way
            self._add_evidence(batch, meas, keep_any)
            if flagged and self.log_lik is not None:
                self._flag_evidence(meas[0], sl, self.gps_test)
            for j, (y, y_hat, P_yy, P_xy) in enumerate(meas):
                self.xs[j], self.Ps[j] = _assimilate_kept(self.steps_j[j], self.xs[j], self.Ps[j], y, y_hat, P_yy,
                                                          P_xy, batch.slices, keeps[j])  # eq. (11)
            y_hats = [m[1] for m in meas]
            P_yys = [m[2] for m in meas]
        w = self.c
        y = attitude.align_blocks(batch.y, y_hats[int(np.argmax(w))], batch.quat_slices)
        if batch.quat_slices:
            y_hats = [attitude.align_blocks(yh, y, batch.quat_slices) for yh in y_hats]
        # moments of the two-component mixture of predictions (the IMM's combined innovation)
        y_hat_c = w[0] * y_hats[0] + w[1] * y_hats[1]
        d = y_hats[0] - y_hats[1]
        S = w[0] * P_yys[0] + w[1] * P_yys[1] + (w[0] * w[1]) * np.outer(d, d)
        R = w[0] * Rs[0] + w[1] * Rs[1]
        if sl is not None:
            flag_before = self.mu[1] > 0.5
            if self.log_lik is not None:
                self.mu = imm.imm_update_probabilities(self.c, self.log_lik)  # step 4
            if cfg.imm_hold is not None and t >= cfg.imm_hold[0]:  # the smoother's backward run in a trailing jam
                t_h, mu_h = cfg.imm_hold[1], cfg.imm_hold[2]
                self.mu = np.asarray(mu_h[min(int(np.searchsorted(t_h, t)), len(t_h) - 1)], dtype=float)
            self.log_lik = None
            if self.gps_test is not None:  # model 1's correction reached the mixed estimates by its probability
                self.gps_test.rollback.weigh_last(t, float(self.mu[0]))
            if self.gps_test is not None and pulled is None:
                refused = not keeps[0][batch.adaptive_index]
                pulled = self._switch_rollback(t, flag_before, refused, (y0 - y_hat0)[sl])
            elif pulled is not None:  # the test's alarm did it
                self._pending = None
            if self.offset is None:
                self.xs, self.Ps, self.c = imm.imm_mix(self.xs, self.Ps, self.mu, self.Pi)  # step 1 of next cycle
            else:
                self.xs, self.Ps, self.c = imm.imm_mix_offset(self.xs, self.Ps, self.mu, self.Pi, self.offset,
                                                              self.steps.combine)  # compiled or numpy
            if pulled is not None:  # the test's alarm: what the window's fixes pulled in, undone in both models
                undone = [gps_rollback.undo(self.xs[j], self.Ps[j], *pulled) for j in range(2)]
                self.xs, self.Ps = [u[0] for u in undone], [u[1] for u in undone]
                if self.offset is None:  # imm_mix's stacked arrays
                    self.xs, self.Ps = np.stack(self.xs), np.stack(self.Ps)
        return y - y_hat_c, S, R, keep_any

    _pending = None  # (stamp, innovation) of a switch to model 2 on a fix model 1's gate refused, awaiting the next

    def _switch_rollback(self, t, flag_before, refused, nu):
        """The rollback (estimation.gps_rollback) when the IMM itself decided GPS went bad on a fix model 1's gate
        refused (a ramp's fix beyond the gate before the mean test fired), once the next fix confirms it
        (refused again, model 2 still ahead): a lone outlier that moved the probability (300 m: inside model
        2's offset budget) is followed by a good fix and triggers nothing (the outlier bar).  Then model 1
        is in re-acquisition.  Only the corrections' part along the refused fix's innovation ``nu`` (model 1's,
        GPS rows) is undone: the fault's direction, the only one it can have pulled the earlier fixes in (a
        jump after good GPS pulled nothing, and the cross-track information of the second before it is
        kept; estimation.gps_rollback).  Returns (d, F) or None."""
        pending, self._pending = self._pending, None
        if pending is not None:
            if not (refused and self.mu[1] > 0.5):
                return None
            self.gps_test.dead_reckon()
            t_p, nu_p = pending
            return self.gps_test.rollback.take(t, since=t_p, along=nu_p)
        if not flag_before and self.mu[1] > 0.5 and refused:
            self._pending = (t, np.array(nu, dtype=float))
        return None

    def _flag_evidence(self, meas0, sl, window):
        """A GPS fix model 1 rejects by the sequential test counts for it as one at the test's statistic.

        At an alarm its density under model 1 is evaluated at the gate's normalised innovation instead of
        its own d^2 (smaller: it passed the gate), i.e. log rho_1 -= (gate - d^2) / 2; the same rule as a
        gated fix, whose d^2 is above the gate.  Without it a drag-off that model 1 follows closely (d^2 ~ 10
        per fix) would never favour model 2.  In re-acquisition (the window consistent but shorter than
        half its length) at the window's own statistic T (<= the gate) when it exceeds d^2: the evidence
        is the window's, a fix back on the path (T ~ d^2) counts as what it is, a drag-off still under way
        as far off as its mean.
        """
        y, y_hat, P_yy, _ = meas0
        level = window.threshold if window.inconsistent else min(window.last_T, window.threshold)
        self.log_lik[0] -= 0.5 * max(level - block_nis(y[sl] - y_hat[sl], P_yy[sl, sl]), 0.0)

    def _add_evidence(self, batch, meas, keep_any):
        """Bar-Shalom step 3: log rho_j of this instant's data, summed over the cycle (since the last mixing).

        ``imm_evidence`` "gps" (the paper): the GPS block only, at GPS epochs; "all": every
        sample that some model accepted (their joint Gaussian density under model j).
        """
        sl = batch.adaptive_slice
        if self.cfg.imm_evidence == "gps":
            if sl is None or not keep_any[batch.adaptive_index]:
                return
            rows = np.arange(sl.start, sl.stop)
        else:
            rows = rows_of(batch.slices, keep_any)
            if rows.size == 0:
                return
        ll = np.array([gaussian_log_likelihood(y[rows] - y_hat[rows], P_yy[np.ix_(rows, rows)])
                       for y, y_hat, P_yy, _ in meas])
        self.log_lik = ll if self.log_lik is None else self.log_lik + ll


def _velocity_error(cfg, n):
    """The run's :class:`estimation.velocity_error.VelocityError` (``cfg.velocity_error``), or None; the states
    must be there (n = 21) exactly when it is configured."""
    if cfg.velocity_error is None:
        if n == model.N_STATE_VERR:
            raise ValueError(f"a {n}-state run carries the velocity-error states: FilterConfig.velocity_error "
                             f"(sigma, tau) must be given")
        return None
    if n != model.N_STATE_VERR:
        raise ValueError(f"the velocity-error states need the {model.N_STATE_VERR}-state model, got {n} states")
    return velocity_error.VelocityError(*cfg.velocity_error)


def _kernel_consts(steps):
    """A compiled steps object's constants in the kernels' order: SQ1, Q2, forecast weights (wm, wc, c, centre),
    measurement weights (wm, wc, c, centre), normalize, g (estimation.fastukf.FastUKF)."""
    f = steps.fast
    return (f.SQ1, f.Q2, *f.wf, *f.wm, f.normalize, model.GRAVITY)


_ENGINES = {"ukf": _UKFEngine, "aukf": _AUKFEngine, "imm": _IMMEngine}


def make_engine(variant: str, x0, P0, cfg, steps):
    """The filter of ``variant`` as a stepping object (what :func:`run_filter` drives).

    Interface: ``forecast(u_start, u_end, dt, q1_scale, q2_scale)`` (:meth:`TimeGrid.step` gives
    the arguments), ``assimilate(t, vec) -> (nu, P_yy, R, accepted)`` for a MeasurementVector
    (accepted (n_samples,) bool: passed the innovation gate; IMM: in some model),
    ``state() -> (x, P)`` (IMM: the combined estimate), ``run_rows(pass, r, r_end, d, ci)`` (compiled backend:
    a run of rows in one numba call, :mod:`estimation.fastpass_kernels`), and the variant's signals
    (``mu`` for the IMM, ``s_k``/``s_k_time`` lists for the AUKF-CS).  ``steps`` from
    :func:`estimation.steps.make_steps`; ``cfg`` an :class:`estimation.run.FilterConfig`.
    """
    if variant not in _ENGINES:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    return _ENGINES[variant](np.asarray(x0, dtype=float), np.ascontiguousarray(P0, dtype=float), cfg, steps)
