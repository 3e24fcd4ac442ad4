"""Run loops of the three filters of Table 1: UKF (Filter 1), AUKF-CS (Filter 2), IMM (Filter 3).

``run_filter(t_u, u, streams, x0, P0, Q1, Q2, variant=...)`` and the wrappers
``run_ukf``, ``run_aukf``, ``run_imm`` return a :class:`FilterResult`.

Time grid and exact-time processing
    The output grid is the union of the input stamps ``t_u`` and the measurement
    stamps inside ``[t_u[0], t_u[-1]]`` (a stamp within ``time_tol`` of an input stamp
    is that input stamp).  The filter steps from grid point to grid point: the input
    at any instant is the linear interpolation of ``u`` there, and one RK4 step runs
    from one grid point to the next with the input interpolated linearly between
    them, so a GPS fix at t = 10.013 s is assimilated at 10.013 s, not at the nearest
    IMU tick.  Consecutive grid points never straddle an input stamp, so sub-stepping
    reproduces the full-step linear interpolation of :func:`estimation.model.rk4_step`.

Noise of a (partial) step
    The paper defines Q2 per 50 Hz step; we read it as continuous white noise with
    that nominal period: a step of length dt gets ``Q2 * |dt| / q2_period``
    (``q2_period`` = 0.02 s by default).  Q1 is the covariance of one input sample's
    error held over its input interval of length T; a sub-step of length dt inside it
    gets ``Q1 * T / |dt|``, so that the state error it induces over the whole interval
    (prop. to dt^2 Q1) adds up to that of one full step (white noise again).

Backward runs (two-filter smoother, eq. 15-16)
    ``backward=True`` starts from (x0, P0) at ``t_u[-1]`` and runs to ``t_u[0]`` with
    negative dt, inputs and measurements in reverse order.  The result arrays are
    always in ascending time order; the backward filtered estimate at ``time[k]``
    has used the measurements at ``time[k]`` and later.

Predicted estimates
    ``store_predicted=True`` keeps the pre-assimilation mean and covariance at every
    grid point (``x_pred``, ``P_pred``; equal to x, P where nothing was assimilated).

Bad input
    Wrong shapes, non-increasing ``t_u`` or non-finite inputs raise ValueError.  A
    measurement sample with a non-finite value or covariance is skipped at its instant
    and counted (``n_skipped``, ``skipped[name]``); samples outside the input span are
    counted in ``n_outside``.  A non-finite state (never expected) raises
    FloatingPointError naming the time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from estimation import adaptive, imm, model
from estimation.measurements import MeasurementStream, MeasurementVector, merge_streams, stack_measurements
from estimation.steps import make_steps
from estimation.ukf import CUBATURE, SigmaRule, align_quaternion_sign

VARIANTS = ("ukf", "aukf", "imm")


def paper_Q2() -> np.ndarray:
    """Q2 of the paper, section 5: diag(I2, 64e-4, 16e-6 I4, 0.5 I3, 4e-6 I3, 1e-10 I3)."""
    return np.diag(np.r_[1.0, 1.0, 64e-4, np.full(4, 16e-6), np.full(3, 0.5), np.full(3, 4e-6), np.full(3, 1e-10)])


@dataclass(frozen=True, eq=False)
class FilterConfig:
    """Every tuning choice of the filters, with the paper's defaults.

    ``Q2`` (per ``q2_period`` seconds) and ``P0 = 5 Q2`` are the paper's (section 5).
    ``sigma``: sigma point rule (cubature, Arasaratnam & Haykin 2009).
    ``adaptive_stream``: the stream the AUKF-CS scales and the IMM models switch on.
    ``backend``: "auto" (compiled kernels of estimation.fastukf when numba is installed),
    "numba" or "numpy"; both compute the same numbers (tested to 1e-9).
    """

    sigma: SigmaRule = CUBATURE
    backend: str = "auto"
    q2_period: float = 0.02
    normalize_quaternion: bool = True
    time_tol: float = 1e-9
    adaptive_stream: str = "gps"
    aukf_window: int = adaptive.DEFAULT_WINDOW
    imm_gps_scale: float = imm.PAPER_GPS_SCALE
    imm_transition: np.ndarray = field(default_factory=lambda: imm.PAPER_TRANSITION.copy())
    imm_prior: np.ndarray = field(default_factory=lambda: imm.PAPER_PRIOR.copy())
    Q2: np.ndarray = field(default_factory=paper_Q2)

    @property
    def P0(self) -> np.ndarray:
        """P_0|0 = 5 Q2 (paper, section 5)."""
        return 5.0 * self.Q2


@dataclass
class InnovationRecord:
    """Innovations of one stream: per assimilated sample its time, sample index, grid row,
    innovation ``nu (n, m)``, innovation covariance ``S (n, m, m)`` (P_yy block incl. R) and the
    R used (``R (n, m, m)``, scaled for AUKF-CS)."""

    time: np.ndarray
    index: np.ndarray
    row: np.ndarray
    nu: np.ndarray
    S: np.ndarray
    R: np.ndarray


@dataclass
class FilterResult:
    """Output of one run, all arrays in ascending time order over K grid points.

    ``time (K,)``, ``x (K, 16)``, ``P (K, 16, 16)`` filtered; ``at_input (K,)`` True on an
    input stamp; ``at_measurement (K,)`` True where a sample was assimilated;
    ``x_pred``/``P_pred`` pre-assimilation (None unless ``store_predicted``);
    ``innovations[name]``; ``n_skipped`` (non-finite samples), ``skipped[name]``,
    ``n_outside``; AUKF-CS: ``s_k``, ``s_k_time`` per adaptive-stream epoch; IMM:
    ``model_prob (K, 2)`` = posterior model probabilities of the last GPS epoch (the prior
    gamma_0 before the first).  ``direction`` is +1 (forward) or -1 (backward).
    """

    variant: str
    direction: int
    time: np.ndarray
    x: np.ndarray
    P: np.ndarray
    at_input: np.ndarray
    at_measurement: np.ndarray
    innovations: dict[str, InnovationRecord]
    n_skipped: int
    skipped: dict[str, int]
    n_outside: int
    x_pred: np.ndarray | None = None
    P_pred: np.ndarray | None = None
    s_k: np.ndarray | None = None
    s_k_time: np.ndarray | None = None
    model_prob: np.ndarray | None = None

    def at_inputs(self):
        """(time, x, P) restricted to the input stamps."""
        m = self.at_input
        return self.time[m], self.x[m], self.P[m]


# ---------------------------------------------------------------------------------------------
# engines: one per variant, same interface (state, forecast, assimilate)


class _UKFEngine:
    """Filter 1: the UKF.  ``steps`` computes eq. (10)-(11) (numpy or compiled, same maths)."""

    def __init__(self, x0, P0, cfg: FilterConfig, steps):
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
        y_hats = [align_quaternion_sign(yh, y, batch.quat_slices) for yh in y_hats]
        y_hat_c = w[0] * y_hats[0] + w[1] * y_hats[1]
        dy = [yh - y_hat_c for yh in y_hats]
        S = sum(w[j] * (P_yys[j] + np.outer(dy[j], dy[j])) for j in range(2))
        R = w[0] * Rs[0] + w[1] * Rs[1]
        if sl is not None:
            self.mu = imm.imm_update_probabilities(self.c, np.array(log_lik))  # step 4
            self.xs, self.Ps, self.c = imm.imm_mix(self.xs, self.Ps, self.mu, self.Pi)  # step 1 of next cycle
        return y - y_hat_c, S, R


_ENGINES = {"ukf": _UKFEngine, "aukf": _AUKFEngine, "imm": _IMMEngine}


def make_engine(variant: str, x0, P0, cfg: FilterConfig, steps):
    """The filter of ``variant`` as a stepping object (what :func:`run_filter` drives).

    Interface: ``forecast(u_start, u_end, dt, q1_scale, q2_scale)`` (:meth:`TimeGrid.step` gives
    the arguments), ``assimilate(t, vec) -> (nu, P_yy, R)`` for a MeasurementVector,
    ``state() -> (x, P)`` (IMM: the combined estimate), and the variant's signals
    (``mu`` for the IMM, ``s_k``/``s_k_time`` lists for the AUKF-CS).  ``steps`` from
    :func:`estimation.steps.make_steps`.
    """
    if variant not in _ENGINES:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    return _ENGINES[variant](np.asarray(x0, dtype=float), np.ascontiguousarray(P0, dtype=float), cfg, steps)


# ---------------------------------------------------------------------------------------------
# validation and the time grid


def _check_inputs(t_u, u, streams, x0, P0, Q1, Q2):
    t_u = np.asarray(t_u, dtype=float)
    u = np.asarray(u, dtype=float)
    if t_u.ndim != 1 or t_u.shape[0] < 2:
        raise ValueError(f"t_u must have shape (N,) with N >= 2, got {t_u.shape}")
    if u.shape != (t_u.shape[0], model.N_INPUT):
        raise ValueError(f"u must have shape ({t_u.shape[0]}, {model.N_INPUT}), got {u.shape}")
    if not (np.all(np.isfinite(t_u)) and np.all(np.isfinite(u))):
        raise ValueError("t_u and u must be finite (interpolate or cut gaps in the IMU before filtering)")
    if np.any(np.diff(t_u) <= 0.0):
        raise ValueError("t_u must be strictly increasing")
    x0 = np.array(x0, dtype=float)
    if x0.shape != (model.N_STATE,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 must be a finite array of shape ({model.N_STATE},), got {x0.shape}")
    qn = np.linalg.norm(x0[model.QUAT])
    if abs(qn - 1.0) > 1e-3:
        raise ValueError(f"x0 quaternion must have unit norm, got |e| = {qn:.6g}")
    x0[model.QUAT] /= qn
    mats = {}
    for name, M, n in (("P0", P0, model.N_STATE), ("Q2", Q2, model.N_STATE), ("Q1", Q1, model.N_INPUT)):
        if M is None:
            mats[name] = None
            continue
        M = np.asarray(M, dtype=float)
        if M.shape != (n, n) or not np.all(np.isfinite(M)):
            raise ValueError(f"{name} must be a finite ({n}, {n}) matrix, got shape {M.shape}")
        if not np.allclose(M, M.T, rtol=1e-10, atol=1e-14):
            raise ValueError(f"{name} must be symmetric")
        mats[name] = M
    streams = list(streams)
    names = [s.name for s in streams]
    if len(set(names)) != len(names):
        raise ValueError(f"measurement stream names must be unique, got {names}")
    for s in streams:
        if not isinstance(s, MeasurementStream):
            raise ValueError(f"streams must be MeasurementStream objects, got {type(s).__name__}")
    return t_u, u, streams, x0, mats["P0"], mats["Q1"], mats["Q2"]


def _interp_inputs(t_u, u, t):
    k = np.clip(np.searchsorted(t_u, t, side="right") - 1, 0, t_u.shape[0] - 2)
    f = (t - t_u[k]) / (t_u[k + 1] - t_u[k])
    return u[k] + f[:, None] * (u[k + 1] - u[k])


@dataclass
class TimeGrid:
    """The grid a run steps over: union of input and measurement stamps (see the module docstring).

    ``time (K,)``, ``at_input (K,)``, ``row_items`` {row: [(stream index, sample index), ...]},
    ``u_grid (K, 6)`` inputs interpolated at every row, ``T_in (K-1,)`` length of the input
    interval containing [time[r], time[r+1]], ``valid`` per stream (n,) bool (finite value and
    covariance), ``n_outside`` samples outside the input span.  Public so that other passes
    (smoothers) step exactly the grid and noise of :func:`run_filter`.
    """

    time: np.ndarray
    at_input: np.ndarray
    row_items: dict
    u_grid: np.ndarray
    T_in: np.ndarray
    valid: list
    n_outside: int
    q2_period: float

    def step(self, prev: int, r: int):
        """(u_start, u_end, dt, q1_scale, q2_scale) of the step from row prev to row r (either direction).

        Q1 belongs to one input sample held over its interval T: a sub-step dt gets Q1 T/|dt|;
        Q2 is per ``q2_period``: a step dt gets Q2 |dt|/q2_period.
        """
        dt = float(self.time[r] - self.time[prev])
        a = min(r, prev)  # the interval [time[a], time[a+1]]
        return self.u_grid[prev], self.u_grid[r], dt, float(self.T_in[a]) / abs(dt), abs(dt) / self.q2_period

    def measurement(self, r: int, streams, skipped: dict, adaptive_name: str = "gps", layouts: dict | None = None):
        """The MeasurementVector of row r (None if none), counting non-finite samples in ``skipped``."""
        items = self.row_items.get(r)
        if not items:
            return None
        good = []
        for s_idx, j in items:
            if self.valid[s_idx][j]:
                good.append((s_idx, j))
            else:
                skipped[streams[s_idx].name] += 1
        return stack_measurements(streams, good, adaptive_name, layouts)


def build_grid(t_u, u, streams, cfg: FilterConfig) -> TimeGrid:
    """The :class:`TimeGrid` of validated inputs (see :func:`run_filter`) and measurement streams."""
    tol = cfg.time_tol
    events = merge_streams(streams, tol)
    n_total = sum(len(s) for s in streams)
    inside = (events.time >= t_u[0] - tol) & (events.time <= t_u[-1] + tol)
    ev_time = events.time[inside]
    ev_items = [it for it, ok in zip(events.items, inside, strict=True) if ok]
    n_outside = n_total - sum(len(it) for it in ev_items)
    # snap an event within tol of an input stamp onto it
    k = np.clip(np.searchsorted(t_u, ev_time), 1, t_u.shape[0] - 1)
    near = np.where(np.abs(t_u[k - 1] - ev_time) <= np.abs(t_u[k] - ev_time), k - 1, k)
    ev_time = np.where(np.abs(t_u[near] - ev_time) <= tol, t_u[near], np.clip(ev_time, t_u[0], t_u[-1]))
    grid = np.union1d(t_u, ev_time)
    at_input = np.zeros(grid.shape[0], dtype=bool)
    at_input[np.searchsorted(grid, t_u)] = True
    row_items: dict[int, list] = {}
    for r, it in zip(np.searchsorted(grid, ev_time), ev_items, strict=True):
        row_items.setdefault(int(r), []).extend(it)
    # length of the input interval that contains [grid[r], grid[r+1]]
    seg = np.clip(np.searchsorted(t_u, grid[:-1], side="right") - 1, 0, t_u.shape[0] - 2)
    valid = [  # a sample is used only if its value and covariance are finite
        (np.all(np.isfinite(s.values), axis=1) & np.all(np.isfinite(s.R), axis=(1, 2))).tolist() for s in streams
    ]
    return TimeGrid(
        grid, at_input, row_items, _interp_inputs(t_u, u, grid), t_u[seg + 1] - t_u[seg], valid, int(n_outside),
        float(cfg.q2_period),
    )


def run_filter(
    t_u,
    u,
    streams: Sequence[MeasurementStream],
    x0,
    P0=None,
    Q1=None,
    Q2=None,
    *,
    variant: str = "ukf",
    config: FilterConfig | None = None,
    backward: bool = False,
    store_predicted: bool = False,
) -> FilterResult:
    """Run Filter 1/2/3 (``variant`` = "ukf" | "aukf" | "imm") over the inputs and streams.

    t_u (N,) strictly increasing input stamps [s]; u (N, 6) measured inputs; streams:
    MeasurementStream objects (see :mod:`estimation.measurements`); x0 (16,), P0 (16, 16)
    the estimate at t_u[0] (t_u[-1] if ``backward``); Q1 (6, 6) input noise per input
    sample (None: no input noise); Q2 (16, 16) additive noise per ``config.q2_period``.
    P0 / Q2 default to the paper's (``config.P0``, ``config.Q2``).
    """
    cfg = config or FilterConfig()
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    t_u, u, streams, x0, P0, Q1, Q2 = _check_inputs(
        t_u, u, streams, x0, cfg.P0 if P0 is None else P0, Q1, cfg.Q2 if Q2 is None else Q2
    )
    g = build_grid(t_u, u, streams, cfg)
    grid, at_input, K = g.time, g.at_input, g.time.shape[0]

    steps = make_steps(cfg.backend, Q1, Q2, cfg.sigma, cfg.normalize_quaternion)
    engine = make_engine(variant, x0, P0, cfg, steps)
    x_out = np.empty((K, model.N_STATE))
    P_out = np.empty((K, model.N_STATE, model.N_STATE))
    x_pred = np.empty_like(x_out) if store_predicted else None
    P_pred = np.empty_like(P_out) if store_predicted else None
    at_meas = np.zeros(K, dtype=bool)
    prob = np.empty((K, 2)) if variant == "imm" else None
    skipped = {s.name: 0 for s in streams}
    rec: dict[str, list] = {s.name: [] for s in streams}
    layouts: dict = {}

    order = range(K - 1, -1, -1) if backward else range(K)
    prev = None
    for r in order:
        t = float(grid[r])
        if prev is not None:
            engine.forecast(*g.step(prev, r))
        if store_predicted:
            x_pred[r], P_pred[r] = engine.state()
        batch = g.measurement(r, streams, skipped, cfg.adaptive_stream, layouts)
        if batch is not None:
            nu, S, R = engine.assimilate(t, batch)
            at_meas[r] = True
            for name, j, sl in zip(batch.names, batch.indices, batch.slices, strict=True):
                rec[name].append((t, j, r, nu[sl], S[sl, sl], R[sl, sl]))
        x_out[r], P_out[r] = engine.state()
        if prob is not None:
            prob[r] = engine.mu
        prev = r
    finite = np.all(np.isfinite(x_out), axis=1) & np.all(np.isfinite(P_out), axis=(1, 2))
    if not finite.all():  # never expected: the covariances are kept positive definite
        first = np.nonzero(~finite)[0][-1 if backward else 0]
        raise FloatingPointError(f"{variant}: non-finite state at t = {grid[first]:.6f} s")

    innovations = {}
    for s in streams:
        lst = sorted(rec[s.name], key=lambda e: e[0])
        m = s.dim
        innovations[s.name] = InnovationRecord(
            time=np.array([e[0] for e in lst], dtype=float),
            index=np.array([e[1] for e in lst], dtype=int),
            row=np.array([e[2] for e in lst], dtype=int),
            nu=np.array([e[3] for e in lst], dtype=float).reshape(-1, m),
            S=np.array([e[4] for e in lst], dtype=float).reshape(-1, m, m),
            R=np.array([e[5] for e in lst], dtype=float).reshape(-1, m, m),
        )
    result = FilterResult(
        variant=variant,
        direction=-1 if backward else 1,
        time=grid,
        x=x_out,
        P=P_out,
        at_input=at_input,
        at_measurement=at_meas,
        innovations=innovations,
        n_skipped=int(sum(skipped.values())),
        skipped=skipped,
        n_outside=g.n_outside,
        x_pred=x_pred,
        P_pred=P_pred,
        model_prob=prob,
    )
    if variant == "aukf":
        o = np.argsort(engine.s_k_time, kind="stable")
        result.s_k = np.asarray(engine.s_k, dtype=float)[o]
        result.s_k_time = np.asarray(engine.s_k_time, dtype=float)[o]
    return result


def run_ukf(t_u, u, streams, x0, P0=None, Q1=None, Q2=None, **kw) -> FilterResult:
    """Filter 1 (UKF); see :func:`run_filter`."""
    return run_filter(t_u, u, streams, x0, P0, Q1, Q2, variant="ukf", **kw)


def run_aukf(t_u, u, streams, x0, P0=None, Q1=None, Q2=None, **kw) -> FilterResult:
    """Filter 2 (AUKF-CS, eq. 13-14); ``result.s_k`` at the GPS epochs; see :func:`run_filter`."""
    return run_filter(t_u, u, streams, x0, P0, Q1, Q2, variant="aukf", **kw)


def run_imm(t_u, u, streams, x0, P0=None, Q1=None, Q2=None, **kw) -> FilterResult:
    """Filter 3 (IMM, two UKFs); ``result.model_prob (K, 2)``; see :func:`run_filter`."""
    return run_filter(t_u, u, streams, x0, P0, Q1, Q2, variant="imm", **kw)
