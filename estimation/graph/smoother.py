"""Smoother 4 over a whole flight: keyframes, sliding batch windows, one result (docs/graph.md).

``graph_smooth(t_u, u, streams, x0, config) -> GraphResult`` takes the filters' inputs and
measurement streams (names ``ahrs``, ``tas``, ``baro``, ``gps`` and optionally ``camera``).
The flight is cut into cores of ``config.window`` seconds; each core is solved in one batch
together with ``config.margin`` seconds on either side (solved, then discarded), so run time
grows linearly with the flight and memory is bounded by one window.  TAS is used only for the
starting path (no wind states in the graph: docs/graph.md, "TAS").
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import gtsam
import numpy as np

from estimation import model
from estimation.graph import factors, initial
from estimation.graph.dense import densify
from estimation.graph.keyframes import imu_steps, keyframe_times, nearest_keyframe
from estimation.graph.solve import WindowData, solve_window


@dataclass(frozen=True)
class GraphConfig:
    """Smoother 4 settings; the noise levels come from the filters' Q1, Q2 and P0 (:meth:`from_filter_noise`)."""

    kernel: str = "cauchy_gm"  # L2, then Cauchy, then Geman-McClure (docs/graph.md, "Robust kernel")
    kernel_k: float = 2.5  # whitened residual scale of the M-estimators
    keyframe_rate: float = 10.0  # Hz, at least (GPS and camera stamps are keyframes too)
    window: float = 120.0  # s, core of a batch window
    margin: float = 30.0  # s solved on either side of a core and discarded
    accel_sigma: float = 0.1  # m/s^2 per IMU sample
    gyro_sigma: float = 0.003  # rad/s per IMU sample
    imu_period: float = 0.02  # s
    bias_walk_acc: float = 2e-4  # (m/s^2)^2 / s
    bias_walk_gyro: float = 5e-9  # (rad/s)^2 / s
    # the IMU's scale and cross-axis error as a walk of the bias states, (m/s^2)^2/s and (rad/s)^2/s, added to the
    # walks above (docs/graph.md, "IMU scale error"; pipeline.stages.graph_variant.scale_error_walks); 0: none
    scale_walk_acc: float = 0.0
    scale_walk_gyro: float = 0.0
    integration_sigma: float = 1e-3  # m/sqrt(s), position integration noise: keeps the marginals well conditioned
    bias_sigmas: np.ndarray = field(default_factory=lambda: np.r_[np.full(3, 0.2), np.full(3, 0.0087)])
    ahrs_time_constant: float = 0.0  # s, AHRS error correlation time for a white equivalent R x 2 tau f (0: per sample)
    gauge_velocity_sigma: float = 100.0  # m/s, weak prior on the first velocity (keeps a GPS-less window solvable)
    max_iterations: int = 100
    relative_error_tol: float = 1e-6
    gnc_inlier_probability: float = 0.99
    gnc_mu_step: float = 3.0  # GNC control parameter factor per stage (GTSAM default 1.4: same path, 3x the time)
    min_weight: float = 1e-3  # GPS fixes weighted below this are left out of the marginals
    # GPS offset states (docs/graph.md, "GPS offset states"): off by default (measured: no gain in jams, 10-17x
    # the run time).  First-order Gauss-Markov with the filters' jamming budget (SensorSpecs.gps_offset(), IMM
    # model 2): sigma = gps_jammed 250 m, tau = 2 sigma^2 / drift^2 = 200 s with an rms drift of 25 m/s over 1 s
    gps_offsets: bool = False
    gps_offset_sigma: float = 250.0  # m, stationary sigma per axis
    gps_offset_tau: float = 200.0  # s, correlation time

    @property
    def offsets(self) -> bool:
        return self.gps_offsets

    def __post_init__(self):
        if self.kernel not in factors.KERNELS:
            raise ValueError(f"GraphConfig.kernel must be one of {factors.KERNELS}, got {self.kernel!r}")
        if not (self.keyframe_rate > 0 and self.window > 0 and self.margin >= 0):
            raise ValueError("GraphConfig: keyframe_rate and window must be > 0, margin >= 0")
        if not (self.scale_walk_acc >= 0 and self.scale_walk_gyro >= 0):
            raise ValueError("GraphConfig: scale_walk_acc and scale_walk_gyro must be >= 0")
        if not (self.gps_offset_sigma > 0 and self.gps_offset_tau > 0):
            raise ValueError("GraphConfig: gps_offset_sigma and gps_offset_tau must be > 0")

    @classmethod
    def from_filter_noise(cls, Q1: np.ndarray, Q2: np.ndarray, q2_period: float, P0: np.ndarray, imu_period: float,
                          **kw) -> GraphConfig:
        """The filters' noise: Q1 per IMU sample, the bias random walks of Q2 (per q2_period), bias P0."""
        q1, q2, p0 = np.diag(Q1), np.diag(Q2), np.diag(P0)
        return cls(accel_sigma=float(np.sqrt(q1[:3].mean())), gyro_sigma=float(np.sqrt(q1[3:].mean())),
                   imu_period=imu_period, bias_walk_acc=float(q2[model.BIAS_ACC].mean() / q2_period),
                   bias_walk_gyro=float(q2[model.BIAS_GYRO].mean() / q2_period),
                   bias_sigmas=np.sqrt(p0[model.BIAS_ACC.start:model.BIAS_GYRO.stop]), **kw)

    def imu_params(self) -> gtsam.PreintegrationCombinedParams:
        return factors.imu_params(self.accel_sigma, self.gyro_sigma, self.imu_period,
                                  self.bias_walk_acc + self.scale_walk_acc, self.bias_walk_gyro + self.scale_walk_gyro,
                                  self.integration_sigma)


@dataclass(frozen=True)
class GraphResult:
    """Smoother 4 at the keyframes and IMU stamps: ``time (K,)``, ``x (K, 16)`` (STATE_NAMES), ``P_pos (K, 3, 3)``."""

    time: np.ndarray
    x: np.ndarray
    P_pos: np.ndarray
    keyframes: np.ndarray  # (k,) the keyframe times (the solved states; the rest is estimation.graph.dense)
    gps_time: np.ndarray  # (n,) the GPS fixes used
    gps_weight: np.ndarray  # (n,) their final weights (1 = Gaussian, ~0 = rejected)
    cam_time: np.ndarray  # (c,) camera fixes in the flight
    cam_weight: np.ndarray  # (c,) their final weights
    gps_offset: np.ndarray  # (n, 2) the GPS offset b_N, b_E estimated at each fix (zeros without offset states)
    gps_offset_weight: np.ndarray  # (n,) weight of each fix's "not jammed" factor (~0: the fix carried an offset)
    windows: int
    runtime_s: float


def _info_per_keyframe(kf: np.ndarray, t: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sum the information cov^-1 of the samples (t, cov (n, m, m)) onto their nearest keyframes."""
    m = cov.shape[-1]
    inside = (t >= kf[0]) & (t <= kf[-1])
    info = np.zeros((len(kf), m, m))
    np.add.at(info, nearest_keyframe(kf, t[inside]), np.linalg.inv(cov[inside]))
    ok = np.linalg.det(info) > 0
    out = np.full((len(kf), m, m), np.inf)
    out[ok] = np.linalg.inv(info[ok])
    return out, ok


def graph_smooth(t_u, u, streams, x0, config: GraphConfig | None = None) -> GraphResult:
    """Smoother 4 over [t_u[0], t_u[-1]] (module docstring)."""
    config = config or GraphConfig()
    t0 = _time.perf_counter()
    t_u, u = np.asarray(t_u, float), np.asarray(u, float)
    by = {s.name: s for s in streams}
    missing = {"ahrs", "tas", "baro", "gps"} - set(by)
    if missing:
        raise ValueError(f"graph_smooth needs the streams ahrs, tas, baro, gps; missing {sorted(missing)}")
    gps, cam = by["gps"], by.get("camera")
    span = (t_u[0], t_u[-1])
    gps_in = (gps.times >= span[0]) & (gps.times <= span[1])
    cam_in = np.zeros(0, bool) if cam is None else (cam.times >= span[0]) & (cam.times <= span[1])
    anchors = np.r_[gps.times[gps_in], cam.times[cam_in] if cam is not None else []]
    kf = keyframe_times(span[0], span[1], anchors, config.keyframe_rate)
    q_dr, vel_dr, pos_dr = initial.dead_reckoned(kf, by["ahrs"], by["tas"], by["baro"], np.asarray(x0)[7:9])
    ahrs_q = initial.slerp_quaternions(by["ahrs"].times, by["ahrs"].values, kf)
    ahrs = by["ahrs"]
    ahrs_period = float(np.median(np.diff(ahrs.times))) if len(ahrs) > 1 else np.inf
    ahrs_we = max(2.0 * config.ahrs_time_constant / ahrs_period, 1.0)  # white equivalent of a correlated error
    ahrs_cov, ahrs_ok = _info_per_keyframe(kf, ahrs.times, ahrs_we * factors.attitude_covariance(ahrs.values, ahrs.R))
    baro_var, _ = _info_per_keyframe(kf, by["baro"].times, by["baro"].R)
    baro_alt = np.interp(kf, by["baro"].times, by["baro"].values[:, 0])
    gps_kf = nearest_keyframe(kf, gps.times[gps_in])
    cam_kf = nearest_keyframe(kf, cam.times[cam_in]) if cam is not None else np.zeros(0, int)

    n_win = max(1, int(np.ceil((span[1] - span[0]) / config.window - 1e-9)))
    x = np.zeros((len(kf), model.N_STATE))
    vel_ned = np.zeros((len(kf), 3))
    P_pos = np.zeros((len(kf), 3, 3))
    gps_w = np.ones(int(gps_in.sum()))
    off_w = np.ones(len(gps_w))
    off = np.zeros((len(gps_w), 2))
    cam_w = np.ones(len(cam_kf))
    for w in range(n_win):
        c0 = span[0] + w * config.window
        c1 = span[1] if w == n_win - 1 else c0 + config.window
        sel = np.flatnonzero((kf >= c0 - config.margin) & (kf <= c1 + config.margin))
        lo, hi = sel[0], sel[-1] + 1
        k_loc = kf[lo:hi]
        g_sel = (gps_kf >= lo) & (gps_kf < hi)
        c_sel = (cam_kf >= lo) & (cam_kf < hi)
        pos0 = pos_dr[lo:hi].copy()
        pos0[:, :2] += initial.median_shift(k_loc, pos0, _Fixes(gps.times[gps_in][g_sel], gps.values[gps_in][g_sel]))
        data = WindowData(
            time=k_loc, steps=imu_steps(t_u, u, k_loc), q_init=q_dr[lo:hi], vel_init=vel_dr[lo:hi], pos_init=pos0,
            ahrs_q=ahrs_q[lo:hi], ahrs_cov=ahrs_cov[lo:hi], ahrs_ok=ahrs_ok[lo:hi],
            baro_alt=baro_alt[lo:hi], baro_var=baro_var[lo:hi, 0, 0],
            gps_kf=gps_kf[g_sel] - lo, gps_ne=gps.values[gps_in][g_sel], gps_R=gps.R[gps_in][g_sel],
            cam_kf=cam_kf[c_sel] - lo, cam_ne=cam.values[cam_in][c_sel] if cam is not None else np.zeros((0, 2)),
            cam_R=cam.R[cam_in][c_sel] if cam is not None else np.zeros((0, 2, 2)))
        res = solve_window(data, config)
        core = (k_loc >= c0) & ((k_loc < c1) | (w == n_win - 1))
        idx = np.arange(lo, hi)[core]
        R = model.rotation_body_to_ned(res.quat[core])
        x[idx, model.VEL] = np.einsum("kji,kj->ki", R, res.vel[core])  # NED -> body: R^T v
        vel_ned[idx] = res.vel[core]
        x[idx, model.QUAT] = res.quat[core]
        x[idx, model.POS] = res.pos[core]
        x[idx, 10:16] = res.bias[core]
        P_pos[idx] = res.P_pos[core]
        g_core = np.flatnonzero(g_sel)[(kf[gps_kf[g_sel]] >= c0) & ((kf[gps_kf[g_sel]] < c1) | (w == n_win - 1))]
        in_core = np.isin(np.flatnonzero(g_sel), g_core)
        gps_w[g_core] = res.gps_weight[in_core]
        off_w[g_core] = res.offset_weight[in_core]
        off[g_core] = res.offset[data.gps_kf[in_core]]
        c_core = np.flatnonzero(c_sel)[(kf[cam_kf[c_sel]] >= c0) & ((kf[cam_kf[c_sel]] < c1) | (w == n_win - 1))]
        cam_w[c_core] = res.cam_weight[np.isin(np.flatnonzero(c_sel), c_core)]
    t_out = np.union1d(kf, t_u)
    x_out, P_out = densify(kf, x, vel_ned, P_pos, t_out)
    return GraphResult(time=t_out, x=x_out, P_pos=P_out, keyframes=kf, gps_time=gps.times[gps_in], gps_weight=gps_w,
                       cam_time=cam.times[cam_in] if cam is not None else np.zeros(0), cam_weight=cam_w,
                       gps_offset=off, gps_offset_weight=off_w, windows=n_win, runtime_s=_time.perf_counter() - t0)


@dataclass(frozen=True)
class _Fixes:
    times: np.ndarray
    values: np.ndarray
