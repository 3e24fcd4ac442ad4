"""A short synthetic flight whose truth obeys exactly the filter's model (estimation.model).

Used by the smoother tests until/besides the race simulator: the truth is integrated
with :func:`estimation.model.rk4_step` from the *measured* IMU samples (linear
interpolation across a step, as the filter does), the true biases live in the truth
state, the input noise w1 ~ N(0, Q1) is held over each step and the additive noise
w2 ~ N(0, Q2) is added after it (quaternion renormalised) -- i.e. the discrete model
the UKF assumes.  A filter given (Q1, Q2, R, x0, P0) of this flight is therefore
model-matched, and its (and the smoother's) covariance can be checked against truth.

The IMU samples come from a feedback law evaluated on a one-step prediction, so the
aircraft flies nose-first at ~80 m/s through smooth rolls, pulls and yaws (race-like
attitude rates up to ~1.5 rad/s), with pitch kept well away from +-90 deg (the AHRS
Euler -> quaternion transform is singular there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from estimation import attitude, model
from estimation import measurements as ms


@dataclass
class Flight:
    t: np.ndarray  # (N,) IMU stamps
    u: np.ndarray  # (N, 6) measured IMU
    x_true: np.ndarray  # (N, 16) truth at the IMU stamps
    x0: np.ndarray  # filter prior mean
    P0: np.ndarray  # filter prior covariance
    Q1: np.ndarray  # (6, 6) input noise per step
    Q2: np.ndarray  # (16, 16) additive noise per step
    sensors: dict  # name -> (times, values, noise) raw
    sigmas: dict

    def streams(self, camera: bool = True) -> list:
        """The flight's measurement streams, model-matched (no unmodelled wind on the TAS)."""
        s, sg = self.sensors, self.sigmas
        out = [
            ms.ahrs_stream(*s["ahrs"], sg["ahrs"]),
            ms.tas_stream(*s["tas"], sg["tas"], wind_sigma=0.0),
            ms.baro_stream(*s["baro"], sg["baro"]),
            ms.gps_stream(*s["gps"], sg["gps"]),
        ]
        if camera and "camera" in s:
            out.append(ms.camera_stream(*s["camera"], np.eye(2) * sg["camera"] ** 2))
        return out


DT = 0.02  # 50 Hz IMU
Q1_SIGMA = np.array([0.05, 0.05, 0.05, 2e-3, 2e-3, 2e-3])  # m/s^2, rad/s per step
Q2_SIGMA = np.concatenate([[0.02, 0.02, 0.02], [1e-4] * 4, [0.01] * 3, [1e-4] * 3, [1e-6] * 3])
P0_SIGMA = np.concatenate([[1.0, 1.0, 1.0], [0.0] * 4, [3.0, 3.0, 3.0], [0.05] * 3, [2e-3] * 3])
ATT0_SIGMA = 0.02  # rad, prior attitude error (body rotation vector)


def _controller(x: np.ndarray, t: float, bias: np.ndarray) -> np.ndarray:
    """Measured IMU samples (M, 6) that keep body velocity ~[80, 0, 0] and follow smooth rate commands."""
    omega = np.array([1.5 * np.sin(0.7 * t), 0.25 * np.sin(0.45 * t + 0.3) + 0.05, 0.1 * np.cos(0.3 * t)])
    omega = np.broadcast_to(omega, x.shape[:-1] + (3,))
    vel = x[..., model.VEL]
    g_b = model.gravity_body(x[..., model.QUAT])
    acc = -np.cross(vel, omega) - g_b - 1.0 * (vel - np.array([80.0, 0.0, 0.0]))
    return np.concatenate([acc, omega], axis=-1) + bias


def make_flights(seeds, duration: float = 20.0, gps_rate: float = 5.0, slow_rate: float = 10.0,
                 camera_times=(), camera_sigma: float = 0.3, gps_jam=None) -> list[Flight]:
    """One flight per seed, all integrated together (vectorised over flights).

    ``gps_jam = (start, end, sigma)``: GPS noise sigma [m] instead of 2 m inside [start, end) s
    (the unreliable GPS of the paper; the filters keep assuming 2 m).
    """
    rngs = [np.random.default_rng(s) for s in seeds]
    M = len(rngs)
    N = int(round(duration / DT)) + 1
    t = np.arange(N) * DT
    Q1, Q2 = np.diag(Q1_SIGMA**2), np.diag(Q2_SIGMA**2)
    x0 = np.zeros(16)
    x0[model.VEL] = [80.0, 0.0, 0.0]
    x0[model.QUAT] = model.euler_to_quaternion(0.0, 0.05, 0.3)
    x0[model.POS] = [0.0, 0.0, -50.0]
    P0 = np.diag(P0_SIGMA**2)
    Xi = _xi(x0[model.QUAT])
    P0[model.QUAT, model.QUAT] = ATT0_SIGMA**2 * Xi @ Xi.T + 1e-10 * np.outer(x0[model.QUAT], x0[model.QUAT])
    # the true initial state ~ N(x0, P0), attitude as a body-frame rotation (3 dof)
    xt = x0 + np.stack([r.normal(0.0, P0_SIGMA) for r in rngs])
    rot = Rotation.from_quat(x0[model.QUAT], scalar_first=True) * Rotation.from_rotvec(
        np.stack([r.normal(0, ATT0_SIGMA, 3) for r in rngs]))
    xt[:, model.QUAT] = rot.as_quat(scalar_first=True)
    w1 = np.stack([r.normal(0.0, Q1_SIGMA, (N, 6)) for r in rngs], axis=1)  # (N, M, 6)
    w2 = np.stack([r.normal(0.0, Q2_SIGMA, (N, 16)) for r in rngs], axis=1)
    x_true = np.empty((N, M, 16))
    u = np.empty((N, M, 6))
    x_true[0] = xt
    u[0] = _controller(xt, 0.0, xt[:, 10:16])
    for k in range(N - 1):
        x = x_true[k]
        x_pred = model.rk4_step(x, u[k], u[k], DT)
        u[k + 1] = _controller(x_pred, t[k + 1], x[:, 10:16])
        x_true[k + 1] = attitude.normalize(model.rk4_step(x, u[k], u[k + 1], DT, w1=w1[k]) + w2[k], model.QUAT)
    sig = {"ahrs": np.radians(0.5), "tas": 0.5, "baro": 1.0, "gps": 2.0, "camera": camera_sigma}
    slow = np.arange(0, N, int(round(1 / (slow_rate * DT))))
    g = np.arange(0, N, int(round(1 / (gps_rate * DT))))
    c = np.searchsorted(t, camera_times)
    flights = []
    for i, rng in enumerate(rngs):
        xs = x_true[:, i]
        sensors = {
            "ahrs": (t[slow], model.quaternion_to_euler(xs[slow, 3:7]) + rng.normal(0, sig["ahrs"], (slow.size, 3))),
            "tas": (t[slow], np.linalg.norm(xs[slow, 0:3], axis=1) + rng.normal(0, sig["tas"], slow.size)),
            "baro": (t[slow], -xs[slow, 9] + rng.normal(0, sig["baro"], slow.size)),
            "gps": (t[g], xs[g, 7:9] + rng.normal(0, 1.0, (g.size, 2)) * _gps_sigma(t[g], sig["gps"], gps_jam)),
        }
        if c.size:
            sensors["camera"] = (t[c], xs[c, 7:9] + rng.normal(0, camera_sigma, (c.size, 2)))
        flights.append(Flight(t, u[:, i].copy(), xs.copy(), x0, P0, Q1, Q2, sensors, sig))
    return flights


def _gps_sigma(t, sigma, jam):
    out = np.full((t.size, 1), sigma)
    if jam is not None:
        out[(t >= jam[0]) & (t < jam[1])] = jam[2]
    return out


def _xi(q):
    w, v = q[0], q[1:]
    return 0.5 * np.vstack([-v, w * np.eye(3) + np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])])
