"""Smoothers for every filter variant: the paper's two-filter smoother (eq. 15-18) and the
unscented RTS smoother (Särkkä 2008).  One entry point: :func:`smooth`.

Two-filter smoother (``method="two_filter"``)
    1. The forward filter (UKF, AUKF-CS or IMM: the engines of :mod:`estimation.engines`, stepped over
       run_filter's grid by :func:`estimation.filter_pass.filter_pass`, which hands each row's covariance
       to a sink instead of storing everything; or a given :func:`estimation.filters.run_filter` result).
    2. The *same* filter run backward in time on the time-reversed model (eq. 15-16):
       inputs and measurements in reverse order, RK4 with negative dt, the same grid
       (union of input and measurement stamps) and the same partial-step noise as the
       forward run, from its own prior at the final time (:func:`default_backward_prior`).
    3. At every grid point t_k, eq. (17)-(18) (:func:`estimation.two_filter.two_filter_combine`)
       fuse the forward *filtered* estimate (measurements at t <= t_k) with the backward
       *predicted* one (t > t_k): every measurement is used exactly once (Fraser &
       Potter 1969).  ``literal_paper=True`` fuses forward filtered with backward
       filtered as eq. (17)-(18) are printed, which counts the measurements at t_k twice.
       With ``FilterConfig.gate_sigma`` set (robust profile) the backward estimate is gated like a
       measurement of x_k (R = P_b), block by block of the error state (``FUSION_BLOCKS``): a block
       where d = x_b - x_f fails the chi-square test against P_f + P_b is not fused
       (:func:`estimation.two_filter.fusion_keep`; ``SmootherResult.fusion_keep``), so a backward
       filter that locked onto a jammed GPS cannot drag the smoother off the forward filter.

    The backward pass combines block by block as it goes, so it keeps no (K, 16, 16)
    array of its own: the backward run's covariance is never stored, only its mean,
    position covariance, diagonal and innovations (for the report).

IMM (Filter 3 / Smoother 3)
    As in the paper, the forward and backward IMM *combined* (moment-matched) estimates
    are fused by eq. (17)-(18); the backward IMM runs the same two models with the same
    Pi (symmetric, so the time-reversed Markov chain has the same transition matrix)
    from gamma_0 = [0.5, 0.5] (its stationary distribution), or, with
    ``FilterConfig.backward_imm_prior = "forward"``, from the forward filter's final model
    probabilities (a flight that ends inside a jammed window starts the backward run in the
    jammed model instead of trusting the jammed GPS half).  Over a trailing jam (``imm_hold``,
    :func:`_trailing_jam`) the backward run holds the forward's model probabilities and starts on its
    end state: it is not independent of the forward there, so those rows are not fused (the smoothed
    estimate is the forward one; docs/smoother.md, "No fusion over a trailing jam").  A single model's
    backward pass instead goes without the GPS its forward refused to the end (:func:`_without_gps_from`)
    and every row is fused.  Smoothed model
    probabilities: mu^s_k(j) ~ mu^f_k(j) c^b_k(j) / pi(j), with mu^f the forward
    posterior and c^b the backward predicted probabilities (data after t_k) and pi the
    stationary distribution -- the two-filter rule for a discrete state, which neglects
    the coupling through the continuous state (Helmick, Blair & Hoffman 1995 do better).

Unscented RTS (``method="urts"``)
    :func:`estimation.urts.urts_pass` over the forward filter's estimates, recomputing
    each forecast.  For the IMM it runs over the combined estimates: both IMM models
    share f and Q (they differ only in R), so the combined Gaussian's forecast is the
    mixture forecast up to the moment matching.

Memory (1 h at 100 Hz = 360 000 grid points; float64 16 x 16 = 2 kB)
    forward x, P (2.2 kB per point; the smoothed x, P overwrite the forward P buffer when
    :func:`smooth` runs the forward pass itself) + slim forward / backward signals (x,
    position covariance, diagonal: 0.33 kB each) + innovations (preallocated per stream).
    ``tests/test_smoother_memory.py`` measures the peak: 4.4 kB per point, 1.6 GB per hour (with the grid's row
    pack, :mod:`estimation.row_pack`, which both passes read).

Coupling to estimation.filters
    The forward and backward passes are :func:`estimation.filter_pass.filter_pass`, the one time loop
    that :func:`estimation.filters.run_filter` runs too, over the same grid (``build_grid``) after the
    same input checks (``_check_inputs``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from estimation import attitude, gps_offset, model
from estimation.filter_pass import StoreCovariance, filter_pass
from estimation.filters import (
    VARIANTS,
    FilterConfig,
    FilterResult,
    TimeGrid,
    _check_inputs,
    build_grid,
)
from estimation.measurements import MeasurementStream
from estimation.smoother_results import FilterSignals, SmootherResult
from estimation.two_filter import two_filter_combine
from estimation.urts import urts_pass
from estimation.velocity_error import VelocityError

__all__ = [
    "METHODS",
    "BackwardPrior",
    "default_backward_prior",
    "smooth",
    "smoothed_model_probabilities",
]

METHODS = ("two_filter", "urts")
BLOCK = 512  # grid points combined per vectorised eq. (17)-(18) call in the backward pass
# blocks of the 15-dim error state (velocity, attitude rotation vector, position, accelerometer and
# gyro biases) that the fusion gate tests one by one, as the innovation gate tests each sensor
FUSION_BLOCK_NAMES = ("velocity", "attitude", "position", "bias_acc", "bias_gyro")
FUSION_BLOCKS = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15))
WIND_BLOCK = slice(15, 17)  # error-state rows of the wind states (18-state runs)
VERR_BLOCK = slice(17, 20)  # error-state rows of the velocity-error states (21-state runs)


# ---------------------------------------------------------------------------------------------
# backward prior


@dataclass(frozen=True)
class BackwardPrior:
    """Prior of the backward filter at the final time (see :func:`default_backward_prior`).

    Standard deviations: ``velocity`` [m/s], ``attitude`` [rad, body rotation vector],
    ``position`` [m]; ``bias_inflation`` multiplies the forward P0's bias variances.
    """

    velocity: float = 10.0
    attitude: float = np.radians(5.0)
    position: float = 100.0
    bias_inflation: float = 100.0


def default_backward_prior(x_end, P0_forward, prior: BackwardPrior = BackwardPrior()):
    """(x_b, P_b) at t_N for the backward filter: the final forward mean, a very wide covariance.

    A UKF needs a proper mean to place sigma points on, so the backward run cannot start
    from zero information like the linear information filter; we centre it on the final
    forward mean and make it uninformative in practice: 10 m/s, 100 m, 100x the forward
    prior's bias variances.  The information it injects (P_b^-1) is what the fusion then
    counts twice; these values are >= 1e4 (position, velocity) and 1e2 (biases) times the
    smoothed variances of a GPS/TAS-aided race, so the double counting is <= 1e-4 resp. 1 %.
    Attitude gets 5 deg (1 sigma) only: the unscented transform of the normalised
    quaternion is accurate only for a small attitude spread, and the AHRS re-determines
    attitude within a few samples, so the prior's attitude information is forgotten
    after a fraction of a second (its double counting is confined to the last samples).
    """
    x = np.array(x_end, dtype=float)
    attitude.normalize(x, model.QUAT)
    P = np.zeros((x.shape[0], x.shape[0]))
    P[model.VEL, model.VEL] = prior.velocity**2 * np.eye(3)
    Xi = attitude.tangent_inverse(x[model.QUAT])
    # rank-3 attitude spread plus a tiny radial variance so that P has a Cholesky factor
    P[model.QUAT, model.QUAT] = prior.attitude**2 * Xi @ Xi.T + 1e-12 * np.outer(x[model.QUAT], x[model.QUAT])
    P[model.POS, model.POS] = prior.position**2 * np.eye(3)
    b = np.r_[model.BIAS_ACC.start : model.BIAS_GYRO.stop]
    P[b, b] = prior.bias_inflation * np.diag(np.asarray(P0_forward, dtype=float))[b]
    if model.has_wind(x):  # the air mass's velocity: as uninformative as the airplane's
        P[model.WIND, model.WIND] = prior.velocity**2 * np.eye(2)
    if x.shape[0] == model.N_STATE_VERR:  # the velocity error: the same (its decay brings it to its sigma in ~tau)
        P[model.VERR, model.VERR] = prior.velocity**2 * np.eye(3)
    return x, P


def smoothed_model_probabilities(mu_forward, c_backward, stationary=None) -> np.ndarray:
    """mu^s ~ mu^f * c^b / pi, normalised (module docstring); arrays (K, r)."""
    mu_forward, c_backward = np.asarray(mu_forward, float), np.asarray(c_backward, float)
    pi = np.full(mu_forward.shape[-1], 1.0 / mu_forward.shape[-1]) if stationary is None else np.asarray(stationary)
    w = mu_forward * c_backward / pi
    return w / np.sum(w, axis=-1, keepdims=True)


def _forward_steps(g: TimeGrid):
    """Per forward step k -> k+1 of the grid: u_start, u_end (K-1, 6), dt, q1_scale, q2_scale (K-1,).

    The vectorised form of :meth:`estimation.grid.TimeGrid.step` (for the RTS pass).
    """
    dt = np.diff(g.time)
    return g.u_grid[:-1], g.u_grid[1:], dt, g.T_in / dt, dt / g.q2_period


# ---------------------------------------------------------------------------------------------
# the backward pass's sink: fusion as the rows come


class _Fuse:
    """Sink of the backward pass: eq. (17)-(18) with the stored forward rows, BLOCK rows at a time.

    Fuses the backward *predicted* estimate (default) or the *filtered* one (``literal_paper``).
    ``out_P`` may be ``P_f`` itself: a block's forward rows are read before they are written.
    """

    def __init__(self, x_f, P_f, out_x, out_P, literal_paper: bool, block: int, gate_sigma=None, forward_from=None):
        self.x_f, self.P_f, self.out_x, self.out_P = x_f, P_f, out_x, out_P
        self.forward_from = x_f.shape[0] if forward_from is None else int(forward_from)  # rows >= it: not fused
        self.literal = literal_paper
        self.wants_pred = not literal_paper
        n = x_f.shape[-1]
        blocks = (FUSION_BLOCKS + ((WIND_BLOCK,) if n > model.N_STATE else ())
                  + ((VERR_BLOCK,) if n > model.N_STATE_WIND else ()))
        self.gate = None if gate_sigma is None else (gate_sigma, blocks)
        self.keep = None if gate_sigma is None else np.ones((x_f.shape[0], len(blocks)), dtype=bool)
        self.bx = np.empty((block, n))
        self.bP = np.empty((block, n, n))
        self.n, self.hi = 0, None  # buffer holds rows hi - 1, hi - 2, ... (arrival order)

    def rows(self, r0, d, x_pred, P_pred, x, P):
        """Rows r0, r0 - 1, ... of the backward pass (arrival order), fused BLOCK rows at a time."""
        if d != -1:
            raise ValueError("the fusion sink takes the backward pass's rows")
        bx, bP = (x, P) if self.literal else (x_pred, P_pred)
        i, k, B = 0, bx.shape[0], self.bx.shape[0]
        while i < k:
            if self.n == 0:
                self.hi = r0 - i + 1
            t = min(k - i, B - self.n)
            self.bx[self.n:self.n + t], self.bP[self.n:self.n + t] = bx[i:i + t], bP[i:i + t]
            self.n += t
            i += t
            if self.n == B:
                self.finish()

    def finish(self):
        if self.n == 0:
            return
        lo, hi = self.hi - self.n, self.hi
        out = two_filter_combine(self.x_f[lo:hi], self.P_f[lo:hi], self.bx[: self.n][::-1], self.bP[: self.n][::-1],
                                 quat=model.QUAT, gate=self.gate)
        own = np.arange(lo, hi) >= self.forward_from  # the backward estimate is not independent there
        self.out_x[lo:hi] = np.where(own[:, None], self.x_f[lo:hi], out[0])
        self.out_P[lo:hi] = np.where(own[:, None, None], self.P_f[lo:hi], out[1])
        if self.gate is not None:
            self.keep[lo:hi] = out[2] & ~own[:, None]
        self.n = 0


def _run_pass(g: TimeGrid, streams, variant: str, x0, P0, Q1, Q2, cfg: FilterConfig, backward: bool, sink):
    """:func:`estimation.filter_pass.filter_pass` -> (FilterSignals, at_measurement (K,), c (K, 2) or None: the
    IMM's predicted model probabilities before each row's data)."""
    out = filter_pass(g, streams, variant, x0, P0, Q1, Q2, cfg, backward, sink)
    sig = FilterSignals(out.direction, out.x, out.P_pos, out.P_diag, out.innovations, int(sum(out.skipped.values())),
                        **out.signals_of(FilterSignals))
    return sig, out.at_measurement, out.signals.get("c")


def _trailing_jam(time, model_prob, window):
    """(t_from, time, mu) for FilterConfig.imm_hold: the flight's trailing GPS-unreliable stretch, or None.

    Where the forward IMM ends with the GPS flagged, the backward filter starts with no absolute
    reference: the jammed GPS agrees with both models under its diffuse prior, and model 1's tighter
    R wins (it then locks onto the jam and rejects the good GPS before it).  Its model evidence
    means something only once it has passed GPS that the forward found good for a whole sequential-
    test window (``window`` s, the time over which a consistent filter's innovations are white).  So
    from the end back to the last such stretch the backward run takes the forward's model
    probabilities at each epoch; before it, its own IMM runs.  None if the flight ends in good GPS.
    """
    first = _after_last_good_window(time, model_prob[:, 1] <= 0.5, window)
    return None if first is None else (float(time[first]), time, np.asarray(model_prob, dtype=float))


def _after_last_good_window(time, good, window):
    """Index of the first sample after the last run of ``good`` samples that spans ``window`` s (0 if there
    is none), or None if that run reaches the last sample."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(good, bool), [0]]).astype(np.int8)))
    starts, stops = edges[::2], edges[1::2]  # runs of good samples [start, stop)
    whole = np.flatnonzero(time[stops - 1] - time[starts] >= window)
    if whole.size == 0:
        return 0
    stop = int(stops[whole[-1]])
    return None if stop == len(good) else stop


def _trailing_rejection(innovations, g_time, window):
    """Grid row from which a single-model forward filter (UKF, AUKF-CS) dead-reckons to the end, or None.

    The same test as :func:`_trailing_jam` with the gate's decisions for the IMM's flag: the last stretch
    of GPS fixes the forward accepted for a whole sequential-test window (``window`` s); if rejected fixes
    follow it to the end, the backward filter starts there with a diffuse prior whose only absolute
    reference is the GPS the forward refused, so it is not independent information (eq. 17-18 are not
    applied).  None if the flight ends in accepted GPS, or without a GPS stream or gate."""
    rec = innovations.get("gps")
    if rec is None or rec.time.size == 0 or rec.accepted.all():
        return None
    first = _after_last_good_window(rec.time, rec.accepted, window)
    return None if first is None else int(np.searchsorted(g_time, rec.time[first]))


def _without_gps_from(g, streams, row):
    """The grid of the backward pass: ``g`` without its GPS fixes from ``row`` on (``g`` if row is None).

    Where a single-model forward filter ends refusing GPS (:func:`_trailing_rejection`), those fixes are what
    its gate found inconsistent with everything before; a backward filter starting there from its
    diffuse prior has nothing to judge them by, locks onto them (a 50-200 m jam) and carries the pull on into the
    rows before (measured on the demo race: Smoother 1 + G 1.53 m against its filter's 1.26 m).  So the backward
    pass goes without those fixes (they are not present, not skipped as non-finite): it dead-reckons from its
    prior with every other sensor (the camera fixes are absolute and independent of the forward's data), stays
    an estimate independent of the forward one, and eq. (17)-(18) apply on every row."""
    names = [s.name for s in streams]
    if row is None or "gps" not in names:
        return g
    keep = ~((g.item_stream == names.index("gps")) & (g.item_row >= row))
    return dataclasses.replace(g, item_row=g.item_row[keep], item_stream=g.item_stream[keep],
                               item_index=g.item_index[keep], _packs=[])


def _stationary(Pi) -> np.ndarray:
    w, V = np.linalg.eig(np.asarray(Pi, dtype=float).T)
    v = np.real(V[:, np.argmin(np.abs(w - 1.0))])
    return v / v.sum()


# ---------------------------------------------------------------------------------------------
# entry point


def smooth(
    variant: str,
    t_u,
    u,
    streams: list[MeasurementStream],
    x0,
    P0=None,
    Q1=None,
    Q2=None,
    *,
    method: str = "two_filter",
    config: FilterConfig | None = None,
    literal_paper: bool = False,
    backward_prior: tuple | BackwardPrior | None = None,
    forward: FilterResult | None = None,
    consume_forward: bool = False,
    block: int = BLOCK,
) -> SmootherResult:
    """Smoother i of Table 1: ``variant`` = "ukf" | "aukf" | "imm" (Filter 1/2/3), ``method`` =
    "two_filter" (paper eq. 15-18, default) | "urts" (Särkkä 2008).

    Arguments as :func:`estimation.run.run_filter` (x0, P0 at ``t_u[0]``).
    ``literal_paper``: two-filter fusion of forward filtered with backward filtered
    (eq. 17-18 as printed; counts y_k twice) instead of backward predicted.
    ``backward_prior``: (x, P) of the backward filter at ``t_u[-1]``, or a
    :class:`BackwardPrior` of standard deviations; default :func:`default_backward_prior`.
    ``forward``: a forward :class:`FilterResult` of the same variant and data, to reuse
    (it is not modified, unless ``consume_forward``: then its covariance buffer ``forward.P`` becomes the
    smoothed covariance, as when the forward filter is run here: 2.6 kB per grid point less at 18 states,
    1 GB for 1 h at 100 Hz; the caller takes what it needs of forward.P first).
    ``block``: grid points per vectorised call -- eq. (17)-(18) fusion (two-filter, ~10 kB
    transient per point) or recomputed forecasts (URTS, at most 256, ~85 kB per point).
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    cfg = config or FilterConfig()
    t_u, u, streams, x0, P0, Q1, Q2 = _check_inputs(
        t_u, u, streams, x0, cfg.P0 if P0 is None else P0, Q1, cfg.Q2 if Q2 is None else Q2
    )
    g = build_grid(t_u, u, streams, cfg)
    K = g.time.shape[0]
    if forward is None:  # our own forward pass: keeps only what the smoother needs
        store = StoreCovariance(K, x0.shape[0])
        signals, at_meas, _ = _run_pass(g, streams, variant, x0, P0, Q1, Q2, cfg, backward=False, sink=store)
        x_f, P_f = signals.x, store.P
        out_P = P_f  # reused: every row is read before the smoothed row is written
    else:
        if forward.direction != 1 or forward.variant != variant or not np.array_equal(forward.time, g.time):
            raise ValueError("forward result does not match this variant and data (direction, variant or grid differ)")
        signals, at_meas = FilterSignals.of(forward), forward.at_measurement.copy()
        x_f, P_f = forward.x, forward.P
        out_P = P_f if consume_forward else np.empty_like(P_f)  # every row is read before it is written
    out_x = np.empty_like(x_f)
    result = SmootherResult(method, variant, literal_paper, g.time, out_x, out_P, g.at_input, at_meas, signals)
    if method == "urts":
        verr = None if cfg.velocity_error is None else VelocityError(*cfg.velocity_error)
        urts_pass(x_f, P_f, *_forward_steps(g), Q1, Q2, cfg.sigma, cfg.normalize_quaternion, out_x, out_P,
                  block=min(block, 256), verr=verr)
        return result
    if isinstance(backward_prior, BackwardPrior) or backward_prior is None:
        xb0, Pb0 = default_backward_prior(x_f[-1], P0, backward_prior or BackwardPrior())
    else:
        xb0, Pb0 = (np.array(a, dtype=float) for a in backward_prior)
        n = x0.shape[0]
        if xb0.shape != (n,) or Pb0.shape != (n, n):
            raise ValueError(f"backward_prior must be (x ({n},), P ({n}, {n})), the forward state's size")
    cfg_b, g_b = cfg, g
    if variant == "imm" and cfg.backward_imm_prior == "forward":
        # the backward IMM starts in the mode the forward filter ended in (not gamma_0 inside a jammed window)
        cfg_b = dataclasses.replace(cfg, imm_prior=np.asarray(signals.model_prob[-1], dtype=float).copy())
        if signals.gps_offset_end is not None:  # ... and in model 2 with the forward's offset (backward_prior)
            cfg_b = dataclasses.replace(cfg_b, gps_offset_prior=gps_offset.backward_prior(
                signals.gps_offset_end, signals.P_pos[-1, :2, :2]),
                imm_hold=_trailing_jam(g.time, signals.model_prob, cfg.gps_window or 1.0))
    # over a trailing jam (imm_hold) the backward IMM is not independent of the forward: it holds the forward's
    # model probabilities, starts on the forward's final mean and offset, and reads the jammed GPS through its
    # offset states.  Eq. (17)-(18) need independent estimates, so there the smoothed estimate is the forward one.
    # (Measured, 11-gate track seeds 42-46, telemetry only: a backward IMM without that GPS instead, as the single
    # model below, gave Smoother 3 10.2 / 6.4 / 6.5 / 4.0 / 2.7 m against 9.4 / 5.7 / 3.4 / 3.4 / 4.1 m: it did not
    # settle on the good GPS before the jam, and the smoothed covariance stayed the forward's.)
    forward_from = None if cfg_b.imm_hold is None else int(np.searchsorted(g.time, cfg_b.imm_hold[0]))
    if variant != "imm" and cfg.gate_sigma is not None:  # a single model: the GPS its gate refused to the end
        g_b = _without_gps_from(g, streams, _trailing_rejection(signals.innovations, g.time, cfg.gps_window or 1.0))
    fuse = _Fuse(x_f, P_f, out_x, out_P, literal_paper, block, cfg.gate_sigma, forward_from)
    result.backward, _, c_b = _run_pass(g_b, streams, variant, xb0, Pb0, Q1, Q2, cfg_b, backward=True, sink=fuse)
    if variant == "imm":
        other = result.backward.model_prob if literal_paper else c_b
        result.model_prob = smoothed_model_probabilities(signals.model_prob, other, _stationary(cfg.imm_transition))
    if fuse.keep is not None:
        result.fusion_keep = fuse.keep
        if result.model_prob is not None:  # a backward filter inconsistent with the forward: its mode evidence neither
            bad = ~fuse.keep.all(axis=1)
            result.model_prob[bad] = signals.model_prob[bad]
    result.backward_prior = (xb0, Pb0)
    return result

