"""The time grid a filter run steps over (exact-time processing, see :mod:`estimation.filters`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from estimation.measurements import merge_streams, stack_measurements


def interp_inputs(t_u, u, t):
    """Inputs u (N, 6) at stamps t_u interpolated linearly at the instants t (clamped to the span)."""
    k = np.clip(np.searchsorted(t_u, t, side="right") - 1, 0, t_u.shape[0] - 2)
    f = (t - t_u[k]) / (t_u[k + 1] - t_u[k])
    return u[k] + f[:, None] * (u[k + 1] - u[k])


@dataclass
class TimeGrid:
    """The grid a run steps over: union of input and measurement stamps (see :mod:`estimation.filters`).

    ``time (K,)``, ``at_input (K,)``; the measurement samples in row order: ``item_row``, ``item_stream``,
    ``item_index`` (S,) (row k's from ``row_start[k]`` to ``row_start[k + 1]``; ``row_items`` {row: [(stream
    index, sample index), ...]} the same as a dict), ``u_grid (K, 6)`` inputs interpolated at every row,
    ``T_in (K-1,)`` length of the input
    interval containing [time[r], time[r+1]], ``valid`` per stream (n,) bool (finite value and
    covariance), ``n_outside`` samples outside the input span.  Public so that other passes
    (smoothers) step exactly the grid and noise of :func:`estimation.run.run_filter`.
    """

    time: np.ndarray
    at_input: np.ndarray
    item_row: np.ndarray
    item_stream: np.ndarray
    item_index: np.ndarray
    u_grid: np.ndarray
    T_in: np.ndarray
    valid: list
    n_outside: int
    q2_period: float
    _packs: list = field(default_factory=list, repr=False, compare=False)

    def step(self, prev: int, r: int):
        """(u_start, u_end, dt, q1_scale, q2_scale) of the step from row prev to row r (either direction).

        Q1 belongs to one input sample held over its interval T: a sub-step dt gets Q1 T/|dt|;
        Q2 is per ``q2_period``: a step dt gets Q2 |dt|/q2_period.
        """
        dt = float(self.time[r] - self.time[prev])
        a = min(r, prev)  # the interval [time[a], time[a+1]]
        return self.u_grid[prev], self.u_grid[r], dt, float(self.T_in[a]) / abs(dt), abs(dt) / self.q2_period

    @property
    def row_start(self) -> np.ndarray:
        """(K + 1,): row k's samples are item_row[row_start[k]:row_start[k + 1]]."""
        return np.searchsorted(self.item_row, np.arange(self.time.shape[0] + 1))

    @property
    def row_items(self) -> dict:
        out: dict[int, list] = {}
        for r, s, j in zip(self.item_row.tolist(), self.item_stream.tolist(), self.item_index.tolist(), strict=True):
            out.setdefault(r, []).append((s, j))
        return out

    def row_pack(self, streams, adaptive_name: str = "gps", gate_sigma=None, exempt=()):
        """Every row's measurement vector packed once (:mod:`estimation.row_pack`), kept for the passes over
        this grid with the same streams and gate (a smoother's forward and backward pass)."""
        from estimation.row_pack import build_row_pack

        key = (adaptive_name, gate_sigma, tuple(exempt))
        for ss, k, pack in self._packs:
            if k == key and len(ss) == len(streams) and all(a is b for a, b in zip(ss, streams, strict=True)):
                return pack
        pack = build_row_pack(self, streams, adaptive_name, gate_sigma, exempt)
        self._packs.append((tuple(streams), key, pack))
        return pack

    def measurement(self, r: int, streams, skipped: dict, adaptive_name: str = "gps", layouts: dict | None = None):
        """The MeasurementVector of row r (None if none), counting non-finite samples in ``skipped``."""
        a, b = np.searchsorted(self.item_row, [r, r + 1])
        if a == b:
            return None
        good = []
        for s_idx, j in zip(self.item_stream[a:b].tolist(), self.item_index[a:b].tolist(), strict=True):
            if self.valid[s_idx][j]:
                good.append((s_idx, j))
            else:
                skipped[streams[s_idx].name] += 1
        return stack_measurements(streams, good, adaptive_name, layouts)


def build_grid(t_u, u, streams, cfg) -> TimeGrid:
    """The :class:`TimeGrid` of validated inputs and measurement streams (``cfg``: a FilterConfig,
    for ``time_tol`` and ``q2_period``); see :func:`estimation.run.run_filter`."""
    tol = cfg.time_tol
    events = merge_streams(streams, tol)
    n_total = sum(len(s) for s in streams)
    inside = (events.time >= t_u[0] - tol) & (events.time <= t_u[-1] + tol)
    ev_time = events.time[inside]
    counts = np.diff(events.start)
    keep = np.repeat(inside, counts)  # per sample: its event is inside the input span
    n_outside = n_total - int(np.count_nonzero(keep))
    # snap an event within tol of an input stamp onto it
    k = np.clip(np.searchsorted(t_u, ev_time), 1, t_u.shape[0] - 1)
    near = np.where(np.abs(t_u[k - 1] - ev_time) <= np.abs(t_u[k] - ev_time), k - 1, k)
    ev_time = np.where(np.abs(t_u[near] - ev_time) <= tol, t_u[near], np.clip(ev_time, t_u[0], t_u[-1]))
    grid = np.union1d(t_u, ev_time)
    at_input = np.zeros(grid.shape[0], dtype=bool)
    at_input[np.searchsorted(grid, t_u)] = True
    # per sample its row (non-decreasing: the events are in time order), in the events' sample order
    item_row = np.repeat(np.searchsorted(grid, ev_time), counts[inside]).astype(np.int64)
    # length of the input interval that contains [grid[r], grid[r+1]]
    seg = np.clip(np.searchsorted(t_u, grid[:-1], side="right") - 1, 0, t_u.shape[0] - 2)
    valid = [  # a sample is used only if its value and covariances (the update's and the gate's) are finite
        np.all(np.isfinite(s.values), axis=1) & np.all(np.isfinite(s.R), axis=(1, 2))
        & (True if s.R_gate is None else np.all(np.isfinite(s.R_gate), axis=(1, 2))) for s in streams
    ]
    return TimeGrid(
        grid, at_input, item_row, events.stream[keep], events.sample[keep], interp_inputs(t_u, u, grid),
        t_u[seg + 1] - t_u[seg], valid, int(n_outside), float(cfg.q2_period),
    )
