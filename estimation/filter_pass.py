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

:func:`estimation.filters.run_filter` and :func:`estimation.smoother.smooth` both call it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from estimation import model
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
    """Innovation records in arrays preallocated per stream (no per-sample Python objects)."""

    def __init__(self, streams):
        self.n = {s.name: 0 for s in streams}
        self.arr = {
            s.name: dict(time=np.empty(len(s)), index=np.empty(len(s), dtype=int), row=np.empty(len(s), dtype=int),
                         nu=np.empty((len(s), s.dim)), S=np.empty((len(s), s.dim, s.dim)),
                         R=np.empty((len(s), s.dim, s.dim)), accepted=np.empty(len(s), dtype=bool))
            for s in streams
        }

    def add(self, t, r, batch, nu, S, R, keep):
        for name, j, sl, ok in zip(batch.names, batch.indices, batch.slices, keep, strict=True):
            a, i = self.arr[name], self.n[name]
            a["time"][i], a["index"][i], a["row"][i], a["accepted"][i] = t, j, r, ok
            a["nu"][i], a["S"][i], a["R"][i] = nu[sl], S[sl, sl], R[sl, sl]
            self.n[name] = i + 1

    def records(self) -> dict[str, InnovationRecord]:
        out = {}
        for name, a in self.arr.items():
            n = self.n[name]
            o = np.argsort(a["time"][:n], kind="stable")
            out[name] = InnovationRecord(**{k: v[:n][o] for k, v in a.items()})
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

    def __call__(self, r, pred, filt):
        self.P[r] = filt[1]
        if self.wants_pred:
            self.x_pred[r], self.P_pred[r] = pred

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


def filter_pass(g: TimeGrid, streams, variant: str, x0, P0, Q1, Q2, cfg, backward: bool, sink) -> PassOutput:
    """Filter 1/2/3 (``variant``) over the grid ``g`` from (x0, P0), forward or backward (module docstring).

    ``sink(r, (x_pred, P_pred), (x, P))`` receives each row's predicted (only if ``sink.wants_pred``, else
    the filtered pair again) and filtered estimate; ``sink.finish()`` is called at the end.  A non-finite
    state (never expected: covariances are kept positive definite) raises FloatingPointError naming the time.
    """
    K = g.time.shape[0]
    steps = make_steps(cfg.backend, Q1, Q2, cfg.sigma, cfg.normalize_quaternion)
    steps.check(streams)  # a model the backend cannot run: one clear error before any step
    engine = make_engine(variant, x0, P0, cfg, steps)
    n = np.shape(x0)[0]
    x = np.empty((K, n))
    P_pos = np.empty((K, 3, 3))
    P_diag = np.empty((K, n))
    at_meas = np.zeros(K, dtype=bool)
    pre = {name: np.empty((K,) + np.shape(getattr(engine, a))) for name, a in engine.PRE_SIGNALS.items()}
    post = {name: np.empty((K,) + np.shape(getattr(engine, a))) for name, a in engine.ROW_SIGNALS.items()}
    skipped = {s.name: 0 for s in streams}
    innov = _Innovations(streams)
    layouts: dict = {}
    prev = None
    for r in range(K - 1, -1, -1) if backward else range(K):
        if prev is not None:
            engine.forecast(*g.step(prev, r))  # eq. (10); backward: dt < 0, the time-reversed model (15)
        pred = engine.state() if sink.wants_pred else None
        for name, a in engine.PRE_SIGNALS.items():
            pre[name][r] = getattr(engine, a)
        batch = g.measurement(r, streams, skipped, cfg.adaptive_stream, layouts)
        if batch is not None:
            nu, S, R, keep = engine.assimilate(g.time[r], batch)  # eq. (11); backward: y_{-k}, eq. (16)
            at_meas[r] = True
            innov.add(g.time[r], r, batch, nu, S, R, keep)
        filt = engine.state()
        if not (np.all(np.isfinite(filt[0])) and np.all(np.isfinite(filt[1]))):
            raise FloatingPointError(f"{'backward ' if backward else ''}{variant}: non-finite state at t = "
                                     f"{g.time[r]:.6f} s")
        x[r], P_pos[r], P_diag[r] = filt[0], filt[1][model.POS, model.POS], np.diagonal(filt[1])
        for name, a in engine.ROW_SIGNALS.items():
            post[name][r] = getattr(engine, a)
        sink(r, pred if pred is not None else filt, filt)
        prev = r
    sink.finish()
    return PassOutput(-1 if backward else 1, x, P_pos, P_diag, at_meas, innov.records(), skipped,
                      {**pre, **post, **engine.end_signals()})
