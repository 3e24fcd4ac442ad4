"""One filter pass over a run's grid, forward or backward: the one time loop of every filter and smoother.

:func:`filter_pass` steps an engine (:mod:`estimation.engines`: UKF, AUKF-CS, IMM) from grid point to
grid point (eq. 10; backward: dt < 0, the time-reversed model of eq. 15), assimilates each row's
measurement vector (eq. 11; backward: y_{-k}, eq. 16), records the innovations and keeps per row the
filtered mean, position covariance and diagonal.  The covariances go to a ``sink`` that decides what to
keep (:class:`StoreCovariance`: every filtered P, and the predicted x, P if asked; the smoother's fusion
sink combines them as they come).  The variant's own signals are asked of the engine, never branched on:
``engine.PRE_SIGNALS`` (per row, before the row's data: the IMM's predicted model probabilities c),
``engine.ROW_SIGNALS`` (per row, after it: the IMM's model probabilities) and ``engine.end_signals()``
(at the end: the AUKF-CS's s_k, the IMM's final GPS offset).

With the compiled backend the rows between two adaptive-stream (GPS) epochs are stepped inside one numba
call (``engine.run_rows``, :mod:`estimation.fastpass_kernels`) on the grid's row pack
(:mod:`estimation.row_pack`); the GPS epochs, numerical fallbacks and the numpy backend's rows are stepped
here, row by row, on the engines' Python.  Both write the same per-row arrays, innovation records (one slot
per packed sample) and sink chunks (``sink.rows``, 512 rows at a time).

:func:`estimation.filters.run_filter` and :func:`estimation.smoother.smooth` both call it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from estimation import model, velocity_error
from estimation.engines import make_engine
from estimation.grid import TimeGrid
from estimation.steps import make_steps

__all__ = ["InnovationRecord", "PassOutput", "StoreCovariance", "filter_pass"]


@dataclass
class InnovationRecord:
    """Innovations of one stream: per assimilated sample its time, sample index, grid row,
    innovation ``nu (n, m)``, innovation covariance ``S (n, m, m)`` (P_yy block incl. R), the
    R used (``R (n, m, m)``, scaled for AUKF-CS) and ``accepted (n,)``: passed the innovation
    gate and was assimilated (always True without a gate; IMM: accepted by some model)."""

    time: np.ndarray
    index: np.ndarray
    row: np.ndarray
    nu: np.ndarray
    S: np.ndarray
    R: np.ndarray
    accepted: np.ndarray

    @property
    def n_rejected(self) -> int:
        return int(np.count_nonzero(~self.accepted))


class _Innovations:
    """Innovation records in arrays preallocated per sample of the grid's row pack (estimation.row_pack): sample
    k's record sits at k (its nu at ``pack.flat[k]``), written by the compiled rows and by Python rows alike;
    per stream they come out in time order (the pack's order)."""

    def __init__(self, pack, streams):
        self.pack, self.streams = pack, streams
        self.nu = np.zeros(pack.y.shape[0])
        self.S = np.zeros(pack.R.shape[0])  # per sample its dim x dim block at pack.roff, row-major
        self.R = np.zeros(pack.R.shape[0])
        self.accepted = np.zeros(pack.row.shape[0], dtype=np.bool_)

    def add(self, r, batch, nu, S, R, keep):
        """The stacked vector's records of a row stepped in Python (its samples are the pack's row r, in order)."""
        k0 = self.pack.row_start[r]
        for i, (sl, ok) in enumerate(zip(batch.slices, keep, strict=True)):
            k, d = k0 + i, sl.stop - sl.start
            f, o = self.pack.flat[k], self.pack.roff[k]
            self.nu[f:f + d] = nu[sl]
            self.S[o:o + d * d], self.R[o:o + d * d] = S[sl, sl].ravel(), R[sl, sl].ravel()
            self.accepted[k] = ok

    def arrays(self):
        return self.nu, self.S, self.R, self.accepted

    def records(self, time) -> dict[str, InnovationRecord]:
        pk, out = self.pack, {}
        for s_idx, s in enumerate(self.streams):
            k = np.flatnonzero(pk.stream == s_idx)
            d = s.dim
            blk = pk.roff[k][:, None] + np.arange(d * d)
            out[s.name] = InnovationRecord(time=time[pk.row[k]], index=pk.index[k], row=pk.row[k],
                                           nu=self.nu[pk.flat[k][:, None] + np.arange(d)],
                                           S=self.S[blk].reshape(-1, d, d), R=self.R[blk].reshape(-1, d, d),
                                           accepted=self.accepted[k])
        return out


class StoreCovariance:
    """Sink that keeps the filtered covariance of every row (``P``) and, with ``predicted``, the
    pre-assimilation mean and covariance (``x_pred``, ``P_pred``; equal to the filtered ones where
    nothing was assimilated)."""

    def __init__(self, K: int, n: int, predicted: bool = False):
        self.P = np.empty((K, n, n))
        self.wants_pred = predicted
        self.x_pred = np.empty((K, n)) if predicted else None
        self.P_pred = np.empty((K, n, n)) if predicted else None

    def rows(self, r0, d, x_pred, P_pred, x, P):
        """Rows r0, r0 + d, ... (arrival order): predicted and filtered means and covariances."""
        k = x.shape[0]
        sl, o = (slice(r0, r0 + k), slice(None)) if d > 0 else (slice(r0 - k + 1, r0 + 1), slice(None, None, -1))
        self.P[sl] = P[o]
        if self.wants_pred:
            self.x_pred[sl], self.P_pred[sl] = x_pred[o], P_pred[o]

    def finish(self):
        pass


@dataclass
class PassOutput:
    """What one pass leaves besides its sink: per row ``x (K, n)``, ``P_pos (K, 3, 3)``, ``P_diag (K, n)``,
    ``at_measurement (K,)``; ``innovations[name]``; ``skipped[name]`` (non-finite samples); ``signals``: the
    engine's per-row (``PRE_SIGNALS`` / ``ROW_SIGNALS`` arrays (K, ...)) and end signals by name."""

    direction: int
    x: np.ndarray
    P_pos: np.ndarray
    P_diag: np.ndarray
    at_measurement: np.ndarray
    innovations: dict[str, InnovationRecord]
    skipped: dict[str, int]
    signals: dict

    def signals_of(self, result_type) -> dict:
        """The signals that are fields of the dataclass ``result_type`` (FilterResult, FilterSignals)."""
        names = {f.name for f in fields(result_type)}
        return {k: v for k, v in self.signals.items() if k in names}


CHUNK = 512  # rows handed to the sink at a time (arrival order); ~1.3 MB of buffers per pass at 18 states


@dataclass
class _Pass:
    """What the engines' compiled rows read and write (estimation.engines ``run_rows``): the grid, the row pack,
    the per-row outputs, the variant's per-row signals, the chunk for the sink and the innovation records."""

    first: int
    grid: tuple
    pack: tuple
    python_row: np.ndarray
    outputs: tuple
    pre: dict
    post: dict
    want_pred: bool
    chunk: tuple
    records: tuple


def filter_pass(g: TimeGrid, streams, variant: str, x0, P0, Q1, Q2, cfg, backward: bool, sink) -> PassOutput:
    """Filter 1/2/3 (``variant``) over the grid ``g`` from (x0, P0), forward or backward (module docstring).

    ``sink.rows(r0, d, x_pred, P_pred, x, P)`` receives the rows r0, r0 + d, ... (d = -1 backward) in chunks:
    their predicted (only if ``sink.wants_pred``, else undefined) and filtered estimates; ``sink.finish()`` is
    called at the end.  With the compiled backend the engine steps runs of rows in one numba call
    (``engine.run_rows``) and hands back the rows it leaves to Python (the adaptive stream's epochs, numerical
    fallbacks); the numpy backend steps every row here.  A non-finite state (never expected: covariances are
    kept positive definite) raises FloatingPointError naming the time.
    """
    K = g.time.shape[0]
    steps = make_steps(cfg.backend, Q1, Q2, cfg.sigma, cfg.normalize_quaternion)
    steps.check(streams)  # a model the backend cannot run: one clear error before any step
    engine = make_engine(variant, x0, P0, cfg, steps)
    pack = g.row_pack(streams, cfg.adaptive_stream, cfg.gate_sigma, cfg.gate_exempt)
    n = np.shape(x0)[0]
    x = np.empty((K, n))
    P_pos = np.empty((K, 3, 3))
    P_diag = np.empty((K, n))
    at_meas = np.zeros(K, dtype=bool)
    pre = {name: np.empty((K,) + np.shape(getattr(engine, a))) for name, a in engine.PRE_SIGNALS.items()}
    post = {name: np.empty((K,) + np.shape(getattr(engine, a))) for name, a in engine.ROW_SIGNALS.items()}
    innov = _Innovations(pack, streams)
    C = CHUNK  # a fixed cost, not per row
    cxp, cPp, cx, cP = np.empty((C, n)), np.empty((C, n, n)), np.empty((C, n)), np.empty((C, n, n))
    d = -1 if backward else 1
    first, r_end = (K - 1, -1) if backward else (0, K)
    verr = engine.verr  # the velocity error's constants travel with the grid's (fastpass_kernels.forecast_step)
    gm = velocity_error.NONE if verr is None else verr.constants()
    p = _Pass(first, (g.time, g.u_grid, g.T_in, g.q2_period, gm),
              (pack.row_start, pack.dim, pack.flat, pack.code, pack.quat, pack.thr, pack.R, pack.roff, pack.params,
               pack.pidx, pack.y, pack.sel, pack.sgn, pack.R_gate), pack.python_row, (x, P_pos, P_diag, at_meas),
              pre, post, bool(sink.wants_pred),
              (cxp, cPp, cx, cP), innov.arrays())
    compiled = steps.compiled
    layouts: dict = {}
    r = r0 = first
    ci = 0
    while r != r_end:
        if compiled:
            status, r, ci = engine.run_rows(p, r, r_end, d, ci)
        if (not compiled or status == 1) and r != r_end and ci < C:  # the row r in Python
            prev = None if r == first else r - d
            if prev is not None:
                engine.forecast(*g.step(prev, r))  # eq. (10); backward: dt < 0, the time-reversed model (15)
            if sink.wants_pred:
                cxp[ci], cPp[ci] = engine.state()
            for name, a in engine.PRE_SIGNALS.items():
                pre[name][r] = getattr(engine, a)
            batch = g.measurement(r, streams, dict.fromkeys(pack.skipped, 0), cfg.adaptive_stream, layouts)
            if batch is not None:
                nu, S, R, keep = engine.assimilate(g.time[r], batch)  # eq. (11); backward: y_{-k}, eq. (16)
                at_meas[r] = True
                innov.add(r, batch, nu, S, R, keep)
            filt = engine.state()
            if not (np.all(np.isfinite(filt[0])) and np.all(np.isfinite(filt[1]))):
                raise FloatingPointError(f"{'backward ' if backward else ''}{variant}: non-finite state at t = "
                                         f"{g.time[r]:.6f} s")
            x[r], P_pos[r], P_diag[r] = filt[0], filt[1][model.POS, model.POS], np.diagonal(filt[1])
            for name, a in engine.ROW_SIGNALS.items():
                post[name][r] = getattr(engine, a)
            cx[ci], cP[ci] = filt
            ci += 1
            r += d
        if ci == C or r == r_end:
            sink.rows(r0, d, cxp[:ci], cPp[:ci], cx[:ci], cP[:ci])
            r0, ci = r, 0
    sink.finish()
    return PassOutput(d, x, P_pos, P_diag, at_meas, innov.records(g.time), dict(pack.skipped),
                      {**pre, **post, **engine.end_signals()})
