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

from estimation import adaptive, attitude, imm, model
from estimation.engines import VARIANTS, make_engine  # noqa: F401  (re-exported)
from estimation.filter_pass import InnovationRecord, StoreCovariance, filter_pass
from estimation.grid import TimeGrid, build_grid, interp_inputs  # noqa: F401  (re-exported)
from estimation.measurements import MeasurementStream
from estimation.ukf import CUBATURE, SigmaRule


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

    Beyond the paper (all off by default, i.e. the paper's filters): ``gate_sigma`` gates every
    sample by its normalised innovation (:mod:`estimation.gating`; 5.0 = PX4 EKF2's default;
    None = no gate; ``gate_exempt``: names of streams never gated);
    ``imm_evidence`` = "gps" (the paper: model likelihood from the GPS block)
    or "all" (every sensor's innovation since the last mixing); ``backward_imm_prior`` =
    "gamma0" (the paper) or "forward" (the smoother's backward IMM starts from the forward
    filter's final model probabilities); ``gps_window`` (s, needs ``gate_sigma``): the sequential
    GPS consistency test over that window (:mod:`estimation.gps_monitor`; IMM: model 1's);
    ``gps_offset`` = (sigma [m], tau [s]) or None: the IMM's model 2 estimates a Gauss-Markov GPS
    position offset (:mod:`estimation.gps_offset`; needs the 18-state model with the wind);
    ``velocity_error`` = (sigma [m/s], tau [s]) or None: the IMU's Gauss-Markov velocity error as three states
    after the wind (:mod:`estimation.velocity_error`; needs the 21-state model).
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
    gate_sigma: float | None = None
    gate_exempt: tuple = ()
    imm_evidence: str = "gps"
    backward_imm_prior: str = "gamma0"
    gps_window: float | None = None
    gps_offset: tuple | None = None
    velocity_error: tuple | None = None  # (sigma [m/s], tau [s]): the velocity-error states (estimation.velocity_error)
    gps_offset_prior: tuple | None = None  # (mean (2,), cov (2, 2)) of model 2's offset at the start; None: stationary
    imm_hold: tuple | None = None  # (t_from, time (K,), mu (K, 2)): model probabilities held at mu(t) for t >= t_from

    def __post_init__(self):
        if self.gate_sigma is not None and not (np.isfinite(self.gate_sigma) and self.gate_sigma > 0):
            raise ValueError(f"gate_sigma must be a positive number or None, got {self.gate_sigma!r}")
        if self.imm_evidence not in ("gps", "all"):
            raise ValueError(f"imm_evidence must be 'gps' or 'all', got {self.imm_evidence!r}")
        if self.backward_imm_prior not in ("gamma0", "forward"):
            raise ValueError(f"backward_imm_prior must be 'gamma0' or 'forward', got {self.backward_imm_prior!r}")
        if self.gps_window is not None and not (np.isfinite(self.gps_window) and self.gps_window > 0):
            raise ValueError(f"gps_window must be a positive number of seconds or None, got {self.gps_window!r}")
        if self.gps_offset is not None:
            from estimation.gps_offset import GpsOffset

            if len(self.gps_offset) != 2:
                raise ValueError(f"gps_offset must be (sigma, tau) or None, got {self.gps_offset!r}")
            GpsOffset(*self.gps_offset)  # positive and finite, or ValueError
        if self.velocity_error is not None:
            from estimation.velocity_error import VelocityError

            if len(self.velocity_error) != 2:
                raise ValueError(f"velocity_error must be (sigma, tau) or None, got {self.velocity_error!r}")
            VelocityError(*self.velocity_error)

    @property
    def P0(self) -> np.ndarray:
        """P_0|0 = 5 Q2 (paper, section 5)."""
        return 5.0 * self.Q2


@dataclass
class FilterResult:
    """Output of one run, all arrays in ascending time order over K grid points.

    ``time (K,)``, ``x (K, n)``, ``P (K, n, n)`` filtered (n = 16, or 18 with the wind); ``at_input (K,)`` True on an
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
    gps_offset_end: tuple | None = None  # IMM with offset states: model 2's final offset (mean, cov)

    @property
    def rejected(self) -> dict[str, int]:
        """Samples per stream that failed the innovation gate (not assimilated)."""
        return {name: rec.n_rejected for name, rec in self.innovations.items()}

    def at_inputs(self):
        """(time, x, P) restricted to the input stamps."""
        m = self.at_input
        return self.time[m], self.x[m], self.P[m]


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
    if x0.ndim != 1 or x0.shape[0] not in model.STATE_SIZES or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 must be a finite array of shape ({model.N_STATE},), ({model.N_STATE_WIND},) "
                         f"(with the wind) or ({model.N_STATE_VERR},) (and the velocity error), got {x0.shape}")
    n_x = x0.shape[0]
    qn = np.linalg.norm(x0[model.QUAT])
    if abs(qn - 1.0) > 1e-3:
        raise ValueError(f"x0 quaternion must have unit norm, got |e| = {qn:.6g}")
    attitude.normalize(x0, model.QUAT)
    mats = {}
    for name, M, n in (("P0", P0, n_x), ("Q2", Q2, n_x), ("Q1", Q1, model.N_INPUT)):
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
    MeasurementStream objects (see :mod:`estimation.measurements`); x0 (n,), P0 (n, n)
    the estimate at t_u[0] (t_u[-1] if ``backward``), n = 16 or 18 (with the wind states,
    :mod:`estimation.model`); Q1 (6, 6) input noise per input sample (None: no input noise);
    Q2 (n, n) additive noise per ``config.q2_period``.
    P0 / Q2 default to the paper's (``config.P0``, ``config.Q2``, 16 states).
    """
    cfg = config or FilterConfig()
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    t_u, u, streams, x0, P0, Q1, Q2 = _check_inputs(
        t_u, u, streams, x0, cfg.P0 if P0 is None else P0, Q1, cfg.Q2 if Q2 is None else Q2
    )
    g = build_grid(t_u, u, streams, cfg)
    sink = StoreCovariance(g.time.shape[0], x0.shape[0], predicted=store_predicted)
    out = filter_pass(g, streams, variant, x0, P0, Q1, Q2, cfg, backward, sink)
    return FilterResult(variant=variant, direction=out.direction, time=g.time, x=out.x, P=sink.P, at_input=g.at_input,
                        at_measurement=out.at_measurement, innovations=out.innovations,
                        n_skipped=int(sum(out.skipped.values())), skipped=out.skipped, n_outside=g.n_outside,
                        x_pred=sink.x_pred, P_pred=sink.P_pred,
                        **out.signals_of(FilterResult))


def run_ukf(t_u, u, streams, x0, P0=None, Q1=None, Q2=None, **kw) -> FilterResult:
    """Filter 1 (UKF); see :func:`run_filter`."""
    return run_filter(t_u, u, streams, x0, P0, Q1, Q2, variant="ukf", **kw)


def run_aukf(t_u, u, streams, x0, P0=None, Q1=None, Q2=None, **kw) -> FilterResult:
    """Filter 2 (AUKF-CS, eq. 13-14); ``result.s_k`` at the GPS epochs; see :func:`run_filter`."""
    return run_filter(t_u, u, streams, x0, P0, Q1, Q2, variant="aukf", **kw)


def run_imm(t_u, u, streams, x0, P0=None, Q1=None, Q2=None, **kw) -> FilterResult:
    """Filter 3 (IMM, two UKFs); ``result.model_prob (K, 2)``; see :func:`run_filter`."""
    return run_filter(t_u, u, streams, x0, P0, Q1, Q2, variant="imm", **kw)
