"""One batch window of Smoother 4: build the factor graph, solve it, read the marginals.

``solve_window(data, config)`` takes the per-keyframe measurements of a window
(:class:`WindowData`, built by :mod:`estimation.graph.smoother`) and returns the keyframe
states with their position covariances.  Kernels (``GraphConfig.kernel``): "l2" (Gaussian
GPS), the M-estimators "huber", "cauchy", "gm" (Geman-McClure), each solved by
Levenberg-Marquardt from the L2 solution, "cauchy_gm" (the default: L2, then Cauchy, then GM, each
from the previous solution), and graduated non-convexity "gnc_gm" / "gnc_tls"
(Yang et al. 2020), which starts from the L2 solution by construction.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, O, V, X

from estimation.graph import factors
from estimation.graph.keyframes import ImuSteps
from estimation.graph.marginals import translation_marginals


@dataclass(frozen=True)
class WindowData:
    """A window's keyframes (K,), IMU sub-steps and measurements mapped onto keyframes."""

    time: np.ndarray  # (K,)
    steps: ImuSteps
    q_init: np.ndarray  # (K, 4) starting attitude
    vel_init: np.ndarray  # (K, 3) starting NED velocity
    pos_init: np.ndarray  # (K, 3) starting NED position
    ahrs_q: np.ndarray  # (K, 4) AHRS attitude at the keyframes
    ahrs_cov: np.ndarray  # (K, 3, 3) body rotation-vector covariance (information of the samples around)
    ahrs_ok: np.ndarray  # (K,) bool: some AHRS sample maps here
    baro_alt: np.ndarray  # (K,)
    baro_var: np.ndarray  # (K,), inf: no sample
    gps_kf: np.ndarray  # (n,) keyframe index of each GPS fix
    gps_ne: np.ndarray  # (n, 2)
    gps_R: np.ndarray  # (n, 2, 2)
    cam_kf: np.ndarray  # (c,)
    cam_ne: np.ndarray  # (c, 2)
    cam_R: np.ndarray  # (c, 2, 2)


@dataclass(frozen=True)
class WindowResult:
    pos: np.ndarray  # (K, 3) NED
    vel: np.ndarray  # (K, 3) NED
    quat: np.ndarray  # (K, 4) body -> NED, scalar first
    bias: np.ndarray  # (K, 6) accelerometer, gyro
    P_pos: np.ndarray  # (K, 3, 3) NED position covariance
    gps_weight: np.ndarray  # (n,) final weight of each GPS fix (1 = as Gaussian, 0 = rejected)
    cam_weight: np.ndarray  # (c,) the same for each camera fix
    iterations: int
    offset: np.ndarray  # (K, 2) GPS offset b_N, b_E at the keyframes (zeros without offset states)
    offset_weight: np.ndarray  # (n,) weight of each fix's "not jammed" factor b = 0 (ones without offset states)


def _initial_values(d: WindowData, offsets: bool) -> gtsam.Values:
    v = gtsam.Values()
    zero = gtsam.imuBias.ConstantBias()
    for k in range(len(d.time)):
        v.insert(X(k), gtsam.Pose3(gtsam.Rot3.Quaternion(*d.q_init[k]), d.pos_init[k]))
        v.insert(V(k), d.vel_init[k])
        v.insert(B(k), zero)
        if offsets:
            v.insert(O(k), np.zeros(2))
    return v


def _graph(d: WindowData, config, kernel: str, fix_scale: np.ndarray | None = None):
    """The window's factor graph.  The position fixes carry the robust ``kernel`` (a camera fix given to the
    wrong gate is an outlier like a GPS one), in the order GPS, camera, then (with GPS offset states) each GPS
    fix's "not jammed" factor b = 0; ``fix_scale`` (one per fix factor) multiplies their covariances (inf:
    factor left out).  Returns the graph, the number of factors before the fixes and the fixes' indices."""
    g = gtsam.NonlinearFactorGraph()
    factors.add_imu_factors(g, config.imu_params(), d.steps, len(d.time), gtsam.imuBias.ConstantBias())
    factors.add_priors(g, config.bias_sigmas, d.vel_init[0], config.gauge_velocity_sigma)
    a = np.flatnonzero(d.ahrs_ok)
    factors.add_attitude_factors(g, a, d.ahrs_q[a], d.ahrs_cov[a], d.pos_init[a])
    b = np.flatnonzero(np.isfinite(d.baro_var))
    factors.add_baro_factors(g, b, d.baro_alt[b], d.baro_var[b], d.pos_init[b, :2])
    offsets = config.offsets
    if offsets:
        factors.add_offset_chain(g, d.time, config.gps_offset_sigma, config.gps_offset_tau)
    n_fixed = g.size()
    n, c = len(d.gps_kf), len(d.cam_kf)
    scale = np.ones(2 * n + c if offsets else n + c) if fix_scale is None else np.asarray(fix_scale, float)
    keep = np.isfinite(scale)
    s = np.where(keep, scale, 1.0)
    sigma_min = np.sqrt(np.linalg.eigvalsh(d.cam_R)[:, 0]) if c else np.zeros(0)
    k_cam = factors.CAMERA_KERNEL_M / sigma_min  # whitened scales
    g_keep, c_keep = keep[:n], keep[n:n + c]
    R_gps = d.gps_R * s[:n, None, None]
    if offsets:
        idx = factors.add_offset_fix_factors(g, d.gps_kf[g_keep], d.gps_ne[g_keep], R_gps[g_keep], kernel,
                                             config.kernel_k)
    else:
        idx = factors.add_horizontal_factors(g, d.gps_kf[g_keep], d.gps_ne[g_keep], R_gps[g_keep],
                                             d.pos_init[d.gps_kf[g_keep], 2], kernel, config.kernel_k)
    idx += factors.add_horizontal_factors(g, d.cam_kf[c_keep], d.cam_ne[c_keep],
                                          (d.cam_R * s[n:n + c, None, None])[c_keep],
                                          d.pos_init[d.cam_kf[c_keep], 2], kernel, k_cam[c_keep])
    if offsets:  # "not jammed": the offset within the fix's own sigma
        z_keep = keep[n + c:]
        sig0 = np.sqrt(np.linalg.eigvalsh(d.gps_R)[:, -1]) * np.sqrt(s[n + c:])
        idx += factors.add_offset_zero_factors(g, d.gps_kf[z_keep], sig0[z_keep], kernel, config.kernel_k)
    return g, n_fixed, idx


def _lm(graph, values, config):
    p = gtsam.LevenbergMarquardtParams()
    p.setMaxIterations(config.max_iterations)
    p.setRelativeErrorTol(config.relative_error_tol)
    opt = gtsam.LevenbergMarquardtOptimizer(graph, values, p)
    result = opt.optimize()
    return result, opt.iterations()


def _gnc(graph, values, n_fixed, known, config, loss):
    """GNC over the fixes; ``known``: factor indices held as inliers (every non-fix factor and the
    camera fixes, whose inlier threshold in their own sigma would reject the right ones: CAMERA_KERNEL_M)."""
    base = gtsam.LevenbergMarquardtParams()
    base.setMaxIterations(config.max_iterations)
    base.setRelativeErrorTol(config.relative_error_tol)
    p = gtsam.GncLMParams(base)
    p.setLossType(loss)
    p.setLambdaStep(config.gnc_mu_step)
    p.setKnownInliers(list(known))
    opt = gtsam.GncLMOptimizer(graph, values, p)
    opt.setInlierCostThresholdsAtProbability(config.gnc_inlier_probability)
    result = opt.optimize()
    w = np.array(opt.getWeights())[n_fixed:]
    return result, w


def solve_window(d: WindowData, config) -> WindowResult:
    """Solve the window's graph with ``config.kernel`` and read the keyframe marginals.

    The IMU's scale-error walks (``config.scale_walk_acc`` / ``scale_walk_gyro``) enter the marginals only, as a
    consider covariance: solved with them the IMU factors no longer hold the path against a held GPS fault (a 100 m
    step held 10 s was followed by 92 m, frozen fixes captured it by 148 m) and the path was less accurate
    (docs/graph.md, "IMU scale error")."""
    marginal_config = config
    walks = bool(config.scale_walk_acc or config.scale_walk_gyro)  # (not config ==: its ndarray field)
    config = dataclasses.replace(config, scale_walk_acc=0.0, scale_walk_gyro=0.0)
    values = _initial_values(d, config.offsets)
    g2, n_fixed, idx2 = _graph(d, config, "l2")
    result, it = _lm(g2, values, config)
    n, c = len(d.gps_kf), len(d.cam_kf)
    weights = np.ones(len(idx2))
    final = g2
    kernel = config.kernel
    if kernel in ("huber", "cauchy", "gm", "cauchy_gm"):
        for stage in (("cauchy", "gm") if kernel == "cauchy_gm" else (kernel,)):
            final, _, idx = _graph(d, config, stage)
            result, it2 = _lm(final, result, config)
            it += it2
        weights = np.array([_robust_weight(final.at(i), result) for i in idx])
    elif kernel in ("gnc_gm", "gnc_tls"):
        loss = gtsam.GncLossType.GM if kernel == "gnc_gm" else gtsam.GncLossType.TLS
        known = list(range(n_fixed)) + idx2[n:n + c]  # the camera fixes follow the GPS fixes
        result, weights = _gnc(g2, result, n_fixed, known, config, loss)
    if kernel != "l2" or walks:  # marginals of the reweighted Gaussian graph at the solution
        scale = np.where(weights > config.min_weight, 1.0 / np.maximum(weights, config.min_weight), np.inf)
        final, _, _ = _graph(d, marginal_config, "l2", scale)
    return _read(d, final, result, weights, it)


def _robust_weight(factor, values) -> float:
    """IRLS weight w(r) of a robust factor at the solution (r = whitened residual norm)."""
    noise = factor.noiseModel()
    r = float(np.linalg.norm(noise.noise().whiten(factor.unwhitenedError(values))))
    return float(noise.robust().weight(r))


def _read(d: WindowData, graph, values, weights, iterations) -> WindowResult:
    K = len(d.time)
    pos, vel, quat, bias = np.zeros((K, 3)), np.zeros((K, 3)), np.zeros((K, 4)), np.zeros((K, 6))
    P_pos = np.zeros((K, 3, 3))
    S_t = translation_marginals(graph, values, [X(k) for k in range(K)])  # body axes (right perturbation)
    for k in range(K):
        pose = values.atPose3(X(k))
        Rn = pose.rotation().matrix()
        pos[k] = pose.translation()
        q = pose.rotation().toQuaternion()
        quat[k] = [q.w(), q.x(), q.y(), q.z()]
        vel[k] = values.atVector(V(k))
        b = values.atConstantBias(B(k))
        bias[k] = np.r_[b.accelerometer(), b.gyroscope()]
        P_pos[k] = Rn @ S_t[k] @ Rn.T
    quat *= np.sign(quat[:, :1] + (quat[:, :1] == 0))
    w = np.asarray(weights, float)
    n, c = len(d.gps_kf), len(d.cam_kf)
    offsets = values.exists(O(0))
    offset = np.array([values.atVector(O(k)) for k in range(K)]) if offsets else np.zeros((K, 2))
    zero_w = w[n + c:] if offsets else np.ones(n)
    return WindowResult(pos, vel, quat, bias, P_pos, w[:n], w[n:n + c], iterations, offset, zero_w)
