"""A fast pass over the telemetry before the video: the camera pose at every frame and its uncertainty.

Per NED axis a linear Kalman filter and Rauch-Tung-Striebel smoother over the IMU stamps with the
state ``[p, v]`` driven by the specific force rotated to NED with the AHRS attitude,

    a_NED = R(AHRS) f + g,        p' = v,  v' = a_NED + w.

The AHRS attitude error puts an acceleration error of ``|f|`` times its sigma into ``a_NED`` (it grows
in high-g turns); that error is slow (a first-order process of the AHRS's time constant ``tau``), and
enters ``w`` as its white equivalent, spectral density ``2 sigma^2 tau`` (estimating it as a state
lets it absorb GPS noise in turns and then drift the pose when the GPS is refused).  GPS north/east and the
baro altitude update it; a GPS fix whose innovation fails the chi-square gate (99.9 %) is rejected, which
is what keeps a jammed or spoofed GPS (a bias of tens to hundreds of metres) out: the pose then coasts on
the IMU with a sigma that grows as it should, and the smoother closes the gap from the fixes after it.
Attitude comes from the AHRS with its sigma.  The projections of the pylons and their search regions
(``vision.guided``) follow from this pose and its sigmas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimation.constants import GRAVITY as G0
from vision.geometry import rotation_from_euler

GATE_CHI2_2DOF = 13.82  # chi-square 99.9 % with 2 degrees of freedom: the GPS outlier gate


@dataclass(frozen=True)
class PoseInputs:
    """Telemetry as plain arrays (telemetry clock [s]); NaN-free rows only."""

    imu_time: np.ndarray  # (n,)
    specific_force: np.ndarray  # (n, 3) body FRD [m/s^2]
    ahrs_time: np.ndarray  # (m,)
    rpy: np.ndarray  # (m, 3) [rad]
    ahrs_sigma: np.ndarray  # (m, 3) roll, pitch, yaw sigma [rad] (dynamic accuracy + turn error)
    gps_time: np.ndarray  # (k,)
    gps_ne: np.ndarray  # (k, 2) [m]
    gps_sigma: float  # [m] per axis, reliable GPS
    baro_time: np.ndarray  # (j,)
    baro_alt: np.ndarray  # (j,) [m above the origin]
    baro_sigma: float  # [m]
    accel_noise: float = 0.1  # [m/s^2] accelerometer white noise per sample
    ahrs_time_constant: float = 3.0  # [s] correlation time of the AHRS error


@dataclass(frozen=True)
class PosePrior:
    """Smoothed CG position (NED) and its sigma per axis, AHRS attitude and its sigma, on a time grid."""

    time: np.ndarray  # (n,)
    position: np.ndarray  # (n, 3)
    sigma: np.ndarray  # (n, 3) [m]
    ahrs_time: np.ndarray
    rpy: np.ndarray  # (m, 3) unwrapped
    rpy_sigma: np.ndarray  # (m, 3)
    gps_rejected: int  # fixes refused by the gate

    def at(self, t: np.ndarray):
        """Position (F, 3), its sigma (F, 3), Euler angles (F, 3) and their sigma (F, 3) at times (F,)."""
        t = np.asarray(t, dtype=float)
        pos = np.stack([np.interp(t, self.time, self.position[:, i]) for i in range(3)], axis=-1)
        sig = np.stack([np.interp(t, self.time, self.sigma[:, i]) for i in range(3)], axis=-1)
        rpy = np.stack([np.interp(t, self.ahrs_time, self.rpy[:, i]) for i in range(3)], axis=-1)
        rsig = np.stack([np.interp(t, self.ahrs_time, self.rpy_sigma[:, i]) for i in range(3)], axis=-1)
        return pos, sig, rpy, rsig

    def covers(self, t: float) -> bool:
        return self.time[0] <= t <= self.time[-1] and self.ahrs_time[0] <= t <= self.ahrs_time[-1]


def _accelerations(inp: PoseInputs):
    """a_NED (n, 3) = R(AHRS) f + g at the IMU stamps, and the sigma (n,) of the attitude-induced error."""
    t = inp.imu_time
    rpy = np.stack([np.interp(t, inp.ahrs_time, np.unwrap(inp.rpy[:, i])) for i in range(3)], axis=-1)
    sig = np.stack([np.interp(t, inp.ahrs_time, inp.ahrs_sigma[:, i]) for i in range(3)], axis=-1)
    cr, sr, cp, sp, cy, sy = (np.cos(rpy[:, 0]), np.sin(rpy[:, 0]), np.cos(rpy[:, 1]), np.sin(rpy[:, 1]),
                              np.cos(rpy[:, 2]), np.sin(rpy[:, 2]))
    R = np.empty((len(t), 3, 3))  # R_B^NED of each sample, as vision.geometry.rotation_from_euler
    R[:, 0] = np.stack([cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy], axis=-1)
    R[:, 1] = np.stack([cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy], axis=-1)
    R[:, 2] = np.stack([-sp, sr * cp, cr * cp], axis=-1)
    a = np.einsum("nij,nj->ni", R, inp.specific_force) + np.array([0.0, 0.0, G0])
    # a small rotation error theta moves R f by |f| theta across f: the largest attitude sigma bounds it
    att = np.max(sig, axis=1)
    return a, np.linalg.norm(inp.specific_force, axis=1) * att


def smooth_pose(inp: PoseInputs) -> PosePrior:
    """Forward Kalman filter and RTS smoother of the three axes at once (see the module docstring)."""
    t = np.asarray(inp.imu_time, dtype=float)
    a, sig_b = _accelerations(inp)
    n = len(t)
    tau = inp.ahrs_time_constant
    # measurements on the IMU grid: GPS north/east (axes 0, 1), baro down (axis 2), at the nearest stamp after
    meas = np.full((n, 3), np.nan)
    r_meas = np.array([inp.gps_sigma**2, inp.gps_sigma**2, inp.baro_sigma**2])
    gi = np.clip(np.searchsorted(t, inp.gps_time), 0, n - 1)
    meas[gi, 0], meas[gi, 1] = inp.gps_ne[:, 0], inp.gps_ne[:, 1]
    bi = np.clip(np.searchsorted(t, inp.baro_time), 0, n - 1)
    meas[bi, 2] = -np.asarray(inp.baro_alt)
    x = np.zeros((3, 2))  # axis, state [p, v]
    first_gps = int(gi[0])
    x[:2, 0] = inp.gps_ne[0]
    x[2, 0] = meas[bi[0], 2]
    # start velocity: GPS / baro displacement over the first second (a race log starts in flight)
    g1 = int(np.searchsorted(inp.gps_time, inp.gps_time[0] + 1.0))
    g1 = min(max(g1, 1), len(inp.gps_time) - 1)
    x[:2, 1] = (inp.gps_ne[g1] - inp.gps_ne[0]) / (inp.gps_time[g1] - inp.gps_time[0])
    b1 = min(max(int(np.searchsorted(inp.baro_time, inp.baro_time[0] + 1.0)), 1), len(inp.baro_time) - 1)
    x[2, 1] = -(inp.baro_alt[b1] - inp.baro_alt[0]) / (inp.baro_time[b1] - inp.baro_time[0])
    sv = 2.0 * np.sqrt(2.0) * inp.gps_sigma  # m/s: two fixes 1 s apart, generously
    P = np.tile(np.diag([inp.gps_sigma**2, sv**2 + 25.0]), (3, 1, 1))
    P[2, 0, 0] = inp.baro_sigma**2
    xs_f, Ps_f, xs_p, Ps_p, Fs = (np.zeros((n, 3, 2)), np.zeros((n, 3, 2, 2)), np.zeros((n, 3, 2)),
                                  np.zeros((n, 3, 2, 2)), np.zeros((n, 2, 2)))
    rejected = 0
    H = np.array([1.0, 0.0])
    for k in range(n):  # the recursion is sequential; each step is a few 2x2 products on the 3 axes at once
        if k > 0:
            dt = t[k] - t[k - 1]
            F = np.array([[1.0, dt], [0.0, 1.0]])
            acc = 0.5 * (a[k] + a[k - 1])
            x = x @ F.T
            x[:, 0] += 0.5 * acc * dt * dt
            x[:, 1] += acc * dt
            qa = (inp.accel_noise**2 + 2.0 * sig_b[k] ** 2 * tau) * dt  # white accelerometer + AHRS error
            Q = qa * np.array([[dt * dt / 3.0, dt / 2.0], [dt / 2.0, 1.0]])
            P = F @ P @ F.T + Q
            Fs[k] = F
        xs_p[k], Ps_p[k] = x, P
        z = meas[k]
        if np.isfinite(z[0]) and k >= first_gps:
            nu = z[:2] - x[:2, 0]
            s = P[:2, 0, 0] + r_meas[:2]
            if np.sum(nu * nu / s) > GATE_CHI2_2DOF:
                rejected += 1
            else:
                x, P = _update(x, P, H, nu, s, (0, 1))
        if np.isfinite(z[2]):
            nu = np.array([z[2] - x[2, 0]])
            x, P = _update(x, P, H, nu, np.array([P[2, 0, 0] + r_meas[2]]), (2,))
        xs_f[k], Ps_f[k] = x, P
    xs, Ps = xs_f.copy(), Ps_f.copy()
    for k in range(n - 2, -1, -1):  # Rauch-Tung-Striebel
        C = Ps_f[k] @ np.swapaxes(Fs[k + 1], -1, -2)[None] @ np.linalg.inv(Ps_p[k + 1])
        xs[k] = xs_f[k] + np.einsum("aij,aj->ai", C, xs[k + 1] - xs_p[k + 1])
        Ps[k] = Ps_f[k] + C @ (Ps[k + 1] - Ps_p[k + 1]) @ np.swapaxes(C, -1, -2)
    sigma = np.sqrt(np.maximum(Ps[:, :, 0, 0], 0.0))
    rpy = np.stack([np.unwrap(inp.rpy[:, i]) for i in range(3)], axis=-1)
    return PosePrior(t, xs[:, :, 0], sigma, np.asarray(inp.ahrs_time, float), rpy, np.asarray(inp.ahrs_sigma),
                     rejected)


def _update(x, P, H, nu, s, axes):
    """Scalar position update of the listed axes (innovation nu, its variance s), Joseph form."""
    x, P = x.copy(), P.copy()
    for j, ax in enumerate(axes):
        K = P[ax] @ H / s[j]
        x[ax] = x[ax] + K * nu[j]
        IKH = np.eye(len(H)) - np.outer(K, H)
        P[ax] = IKH @ P[ax] @ IKH.T + np.outer(K, K) * (s[j] - H @ P[ax] @ H)
    return x, P


def camera_rotation(rpy: np.ndarray, camera) -> np.ndarray:
    """Camera -> NED rotations (F, 3, 3) for Euler angles (F, 3)."""
    return np.stack([rotation_from_euler(*e) @ camera.rotation for e in rpy])
