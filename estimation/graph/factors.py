"""Factors of Smoother 4 (docs/graph.md, "Factors"): IMU preintegration, GPS, camera, baro, AHRS.

Every sensor enters with the covariance of its measurement stream (the filters' R, from the
same sensor specs).  Position-only measurements (GPS and camera north/east, baro altitude) are
``GPSFactor``s on the pose translation whose unmeasured axes get ``UNMEASURED`` m of sigma
(information 1e-8 / m^2: nothing against any real measurement); the AHRS attitude is a
``PriorFactorPose3`` with the same treatment of the translation.
"""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, O, V, X

from estimation.attitude import tangent as quaternion_tangent
from estimation.constants import GRAVITY
from estimation.graph.keyframes import ImuSteps

UNMEASURED = 1e4  # m, sigma of an axis a position factor does not measure
# A camera fix is a gate passage: right, it lies within the gate (half-width ~7 m) up to the timing
# error times the speed (30 ms x 90 m/s = 2.7 m); given to the wrong gate, it is another gate's
# centre, >= 100 m away.  Its robust kernel therefore has a scale in metres, not in its own sigma
# (0.1-0.5 m: the graph's path through a 9 g turn can be 0.4 m off, 4 sigma, and a GPS-scaled
# kernel would reject the fixes that correct it): weight 1/4 at 10 m off, 4e-8 at 350 m.
CAMERA_KERNEL_M = 10.0
KERNELS = ("l2", "huber", "cauchy", "gm", "cauchy_gm", "gnc_gm", "gnc_tls")


def imu_params(accel_sigma: float, gyro_sigma: float, imu_period: float, bias_walk_acc: float,
               bias_walk_gyro: float, integration_sigma: float) -> gtsam.PreintegrationCombinedParams:
    """Preintegration noise: per-sample sigmas -> continuous densities (sigma^2 T), bias random walks [x^2/s]."""
    p = gtsam.PreintegrationCombinedParams.MakeSharedD(GRAVITY)  # NED: gravity +g along down
    p.setAccelerometerCovariance(np.eye(3) * accel_sigma**2 * imu_period)
    p.setGyroscopeCovariance(np.eye(3) * gyro_sigma**2 * imu_period)
    p.setIntegrationCovariance(np.eye(3) * integration_sigma**2)
    p.setBiasAccCovariance(np.eye(3) * bias_walk_acc)
    p.setBiasOmegaCovariance(np.eye(3) * bias_walk_gyro)
    return p


def add_imu_factors(graph, params, steps: ImuSteps, n_kf: int, bias0: gtsam.imuBias.ConstantBias) -> None:
    """One CombinedImuFactor per keyframe interval (Forster et al. 2017), sub-steps by the midpoint rule."""
    acc, gyro, dt = steps.u[:, :3], steps.u[:, 3:], steps.dt
    bounds = np.searchsorted(steps.interval, np.arange(n_kf))
    for k in range(n_kf - 1):
        pim = gtsam.PreintegratedCombinedMeasurements(params, bias0)
        for s in range(bounds[k], bounds[k + 1]):  # C++ calls; the loop is over the log's samples once
            pim.integrateMeasurement(acc[s], gyro[s], dt[s])
        graph.add(gtsam.CombinedImuFactor(X(k), V(k), X(k + 1), V(k + 1), B(k), B(k + 1), pim))


def robust(base, kernel: str, k: float):
    """Wrap a Gaussian noise model in an M-estimator ('l2' and the GNC schemes: none)."""
    m = gtsam.noiseModel.mEstimator
    est = {"huber": m.Huber, "cauchy": m.Cauchy, "gm": m.GemanMcClure}.get(kernel)
    return base if est is None else gtsam.noiseModel.Robust.Create(est.Create(k), base)


def _horizontal_cov(R2: np.ndarray) -> np.ndarray:
    cov = np.zeros((3, 3))
    cov[:2, :2] = R2
    cov[2, 2] = UNMEASURED**2
    return cov


def add_horizontal_factors(graph, kf_index: np.ndarray, ne: np.ndarray, R: np.ndarray, down: np.ndarray,
                           kernel: str = "l2", k=1.0) -> list[int]:
    """North/east fixes (n, 2) with covariances (n, 2, 2) at keyframes, kernel scale ``k`` (one or (n,));
    returns the factor indices."""
    first = graph.size()
    k = np.broadcast_to(np.asarray(k, float), (len(kf_index),))
    for i in range(len(kf_index)):
        noise = robust(gtsam.noiseModel.Gaussian.Covariance(_horizontal_cov(R[i])), kernel, float(k[i]))
        graph.add(gtsam.GPSFactor(X(int(kf_index[i])), np.array([ne[i, 0], ne[i, 1], down[i]]), noise))
    return list(range(first, graph.size()))


def add_baro_factors(graph, kf_index: np.ndarray, altitude: np.ndarray, var: np.ndarray, ne: np.ndarray) -> None:
    """Baro altitude H = -z_E (eq. 9) at keyframes, variances var (n,)."""
    sig = np.full(3, UNMEASURED)
    for i in range(len(kf_index)):
        sig[2] = np.sqrt(var[i])
        graph.add(gtsam.GPSFactor(X(int(kf_index[i])), np.array([ne[i, 0], ne[i, 1], -altitude[i]]),
                                  gtsam.noiseModel.Diagonal.Sigmas(sig)))


def attitude_covariance(q: np.ndarray, R_q: np.ndarray) -> np.ndarray:
    """Quaternion covariances (n, 4, 4) -> body rotation-vector covariances G R G^T (n, 3, 3)."""
    G = quaternion_tangent(q)
    return G @ R_q @ np.swapaxes(G, -1, -2)


def add_attitude_factors(graph, kf_index: np.ndarray, q: np.ndarray, cov_rot: np.ndarray, pos: np.ndarray) -> None:
    """AHRS attitude priors on keyframe poses: rotation block cov_rot (n, 3, 3), translation free."""
    cov = np.zeros((6, 6))
    cov[3:, 3:] = np.eye(3) * UNMEASURED**2
    for i in range(len(kf_index)):
        cov[:3, :3] = cov_rot[i]
        pose = gtsam.Pose3(gtsam.Rot3.Quaternion(*q[i]), pos[i])
        graph.add(gtsam.PriorFactorPose3(X(int(kf_index[i])), pose, gtsam.noiseModel.Gaussian.Covariance(cov)))


def add_priors(graph, bias_sigmas: np.ndarray, vel0: np.ndarray, vel_sigma: float) -> None:
    """Turn-on bias prior (zero mean, the specs' sigmas) and a weak first-velocity prior (gauge)."""
    graph.add(gtsam.PriorFactorConstantBias(B(0), gtsam.imuBias.ConstantBias(),
                                            gtsam.noiseModel.Diagonal.Sigmas(bias_sigmas)))
    graph.add(gtsam.PriorFactorVector(V(0), vel0, gtsam.noiseModel.Isotropic.Sigma(3, vel_sigma)))


# --- GPS offset states (docs/graph.md, "GPS offset states") -------------------------------------------
# O(k) (2,): the horizontal offset b = [b_N, b_E] of the GPS fixes at keyframe k, a first-order
# Gauss-Markov process  b_{k+1} = phi_k b_k + w_k,  phi_k = exp(-dt_k / tau),  Var w_k = sigma^2 (1 - phi_k^2)
# (its exact discretisation: the stationary variance sigma^2 at every keyframe), sigma and tau from the
# sensor specs' jamming budget.  The fix is z = p + b + v (v white, the stream's R); a "no offset" factor
# b = 0 (sigma ``zero_sigma``) with the robust kernel says the receiver is not jammed: rejected where the
# fixes carry an offset, so the chain takes it instead of the path.


def add_offset_chain(graph, time: np.ndarray, sigma: float, tau: float) -> None:
    """Gauss-Markov chain on O(0..K-1) at keyframe times ``time`` (K,): stationary prior and one linear factor
    per interval (a JacobianFactor held exactly by a LinearContainerFactor: the variables are plain vectors)."""
    graph.add(gtsam.PriorFactorVector(O(0), np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, sigma)))
    phi = np.exp(-np.diff(time) / tau)
    s = sigma * np.sqrt(1.0 - phi**2)
    unit = gtsam.noiseModel.Unit.Create(2)
    eye = np.eye(2)
    for k in range(len(time) - 1):  # (b_{k+1} - phi b_k) / s ~ N(0, I), linearised at b = 0: exact
        lin = gtsam.Values()
        lin.insert(O(k), np.zeros(2))
        lin.insert(O(k + 1), np.zeros(2))
        jf = gtsam.JacobianFactor(O(k), -phi[k] / s[k] * eye, O(k + 1), eye / s[k], np.zeros(2), unit)
        graph.add(gtsam.LinearContainerFactor(jf, lin))


def _offset_fix_error(z: np.ndarray):
    """Error of a GPS fix with offset: p_NE + b - z; Jacobians [0 | R[:2]] (pose, right perturbation) and I."""
    def error(this, values, H):
        pose = values.atPose3(this.keys()[0])
        e = pose.translation()[:2] + values.atVector(this.keys()[1]) - z
        if H is not None:
            H[0] = np.hstack([np.zeros((2, 3)), pose.rotation().matrix()[:2, :]])
            H[1] = np.eye(2)
        return e
    return error


def add_offset_fix_factors(graph, kf_index: np.ndarray, ne: np.ndarray, R: np.ndarray, kernel: str = "l2",
                           k=1.0) -> list[int]:
    """GPS north/east fixes z = p + b (n, 2), covariances R (n, 2, 2), kernel scale ``k``; the factor indices."""
    first = graph.size()
    k = np.broadcast_to(np.asarray(k, float), (len(kf_index),))
    for i in range(len(kf_index)):
        noise = robust(gtsam.noiseModel.Gaussian.Covariance(R[i]), kernel, float(k[i]))
        j = int(kf_index[i])
        graph.add(gtsam.CustomFactor(noise, [X(j), O(j)], _offset_fix_error(np.asarray(ne[i], float))))
    return list(range(first, graph.size()))


def add_offset_zero_factors(graph, kf_index: np.ndarray, sigma: np.ndarray, kernel: str = "l2",
                            k=1.0) -> list[int]:
    """"Not jammed": b = 0 at the keyframes of the fixes, sigmas (n,), the robust kernel; the factor indices."""
    first = graph.size()
    k = np.broadcast_to(np.asarray(k, float), (len(kf_index),))
    for i in range(len(kf_index)):
        noise = robust(gtsam.noiseModel.Isotropic.Sigma(2, float(sigma[i])), kernel, float(k[i]))
        graph.add(gtsam.PriorFactorVector(O(int(kf_index[i])), np.zeros(2), noise))
    return list(range(first, graph.size()))
