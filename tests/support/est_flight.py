"""A small synthetic flight for the estimation tests (until the race simulator lands).

The truth is a known kinematic path: analytic Euler angles (a banked, climbing,
weaving turn) and analytic body velocities; body rates follow from the Euler rates,
the specific force from eq. (7) solved for A (A = V_dot - V x omega - g_body), and the
position from integrating R_B^NED V at 1 kHz (cumulative Simpson).  The IMU samples
at 50 Hz are truth + constant biases (b enters as r_m = r + b_r + w_r) + white noise,
so the data are consistent with estimation.model up to the linear-interpolation
error of the inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_simpson

from estimation import measurements as ms
from estimation import model

BIAS_ACC = np.array([0.06, -0.04, 0.08])  # m/s^2
BIAS_GYRO = np.array([0.003, -0.002, 0.0015])  # rad/s
SIG_ACC, SIG_GYRO = 0.05, 0.002  # IMU white noise per 50 Hz sample
SIG_EULER = np.radians(0.5)
SIG_TAS, SIG_BARO, SIG_GPS = 0.5, 1.0, 2.0
SIG_ATT0 = np.radians(2.0)  # initial attitude uncertainty of the tests' x0


def _euler(t):
    """Euler angles and their first derivatives: roll weave, gentle pitch, steady turn."""
    phi = 0.5 * np.sin(0.35 * t) + 0.3
    th = 0.12 * np.sin(0.25 * t + 0.4)
    psi = 0.12 * t + 0.2 * np.sin(0.3 * t)
    dphi = 0.5 * 0.35 * np.cos(0.35 * t)
    dth = 0.12 * 0.25 * np.cos(0.25 * t + 0.4)
    dpsi = 0.12 + 0.2 * 0.3 * np.cos(0.3 * t)
    return (phi, th, psi), (dphi, dth, dpsi)


def _body_velocity(t):
    V = np.stack([70 + 5 * np.sin(0.2 * t), 1.5 * np.sin(0.5 * t), 3 + np.cos(0.3 * t)], axis=-1)
    dV = np.stack([5 * 0.2 * np.cos(0.2 * t), 1.5 * 0.5 * np.cos(0.5 * t), -0.3 * np.sin(0.3 * t)], axis=-1)
    return V, dV


def true_inputs_and_attitude(t):
    (phi, th, psi), (dphi, dth, dpsi) = _euler(t)
    p = dphi - dpsi * np.sin(th)
    q = dth * np.cos(phi) + dpsi * np.cos(th) * np.sin(phi)
    r = -dth * np.sin(phi) + dpsi * np.cos(th) * np.cos(phi)
    omega = np.stack([p, q, r], axis=-1)
    e = model.euler_to_quaternion(phi, th, psi)
    V, dV = _body_velocity(t)
    acc = dV - np.cross(V, omega) - model.gravity_body(e)  # eq. (7) rows 1-3 solved for A
    return np.concatenate([acc, omega], axis=-1), e, V, np.stack([phi, th, psi], axis=-1)


@dataclass
class Flight:
    t_u: np.ndarray
    u: np.ndarray  # measured inputs (biased, noisy)
    u_true: np.ndarray
    truth: np.ndarray  # (N, 16) true state at t_u, with the true biases
    t_gps: np.ndarray
    gps: np.ndarray
    euler: np.ndarray
    tas: np.ndarray
    baro: np.ndarray
    truth_fn: object  # t -> (M, 16) true state anywhere (for off-tick stamps)
    wind: np.ndarray  # (2,) steady horizontal wind [m/s, NED velocity of the air] in the TAS

    def streams(self, gps=True, ahrs=True, tas=True, baro=True, extra=()):
        out = []
        if ahrs:
            out.append(ms.ahrs_stream(self.t_u, self.euler, SIG_EULER))
        if tas:
            out.append(ms.tas_stream(self.t_u, self.tas, SIG_TAS, wind_sigma=0.0))
        if baro:
            out.append(ms.baro_stream(self.t_u, self.baro, SIG_BARO))
        if gps:
            out.append(ms.gps_stream(self.t_gps, self.gps, SIG_GPS))
        return out + list(extra)


def make_flight(duration=20.0, seed=0, gps_offset=0.013, start_down=-100.0, wind=(0.0, 0.0)) -> Flight:
    """``wind``: a steady horizontal wind; the pitot then measures |V - R^T [w_N, w_E, 0]| (airspeed)."""
    rng = np.random.default_rng(seed)
    wind = np.asarray(wind, dtype=float)
    t_hi = np.arange(0.0, duration + 0.2 + 1e-9, 1e-3)
    u_hi, e_hi, V_hi, _ = true_inputs_and_attitude(t_hi)
    vel_ned = np.einsum("nij,nj->ni", model.rotation_body_to_ned(e_hi), V_hi)
    pos_hi = cumulative_simpson(vel_ned, x=t_hi, axis=0, initial=0.0) + [0.0, 0.0, start_down]

    def truth_fn(t):
        t = np.atleast_1d(t)
        _, e, V, _ = true_inputs_and_attitude(t)
        pos = np.stack([np.interp(t, t_hi, pos_hi[:, i]) for i in range(3)], axis=-1)  # 1 kHz, smooth
        x = np.zeros((t.shape[0], model.N_STATE))
        x[:, model.VEL], x[:, model.QUAT], x[:, model.POS] = V, e, pos
        x[:, model.BIAS_ACC], x[:, model.BIAS_GYRO] = BIAS_ACC, BIAS_GYRO
        return x

    t_u = np.round(np.arange(0.0, duration + 1e-9, 0.02), 10)
    u_true, _, _, eul = true_inputs_and_attitude(t_u)
    truth = truth_fn(t_u)
    noise = rng.normal(0.0, 1.0, (t_u.shape[0], 6)) * np.r_[np.full(3, SIG_ACC), np.full(3, SIG_GYRO)]
    u = u_true + np.r_[BIAS_ACC, BIAS_GYRO] + noise
    t_gps = np.arange(gps_offset, duration, 0.2)
    gps = truth_fn(t_gps)[:, 7:9] + rng.normal(0.0, SIG_GPS, (t_gps.shape[0], 2))
    euler = eul + rng.normal(0.0, SIG_EULER, eul.shape)
    R = model.rotation_body_to_ned(truth[:, model.QUAT])
    air = truth[:, model.VEL] - np.einsum("nji,j->ni", R, np.r_[wind, 0.0])
    tas = np.linalg.norm(air, axis=1) + rng.normal(0.0, SIG_TAS, t_u.shape[0])
    baro = -truth[:, 9] + rng.normal(0.0, SIG_BARO, t_u.shape[0])
    return Flight(t_u, u, u_true, truth, t_gps, gps, euler, tas, baro, truth_fn, wind)


def with_wind_states(x0, P0, Q2, wind_sigma, wind_walk_var=0.0):
    """The 18-state form of a 16-state setup: wind states at zero with prior sigma ``wind_sigma`` [m/s]
    and a random-walk variance ``wind_walk_var`` per Q2 period."""
    n = model.N_STATE_WIND
    P, Q = np.zeros((n, n)), np.zeros((n, n))
    P[:16, :16], Q[:16, :16] = P0, Q2
    P[model.WIND, model.WIND] = wind_sigma**2 * np.eye(2)
    Q[model.WIND, model.WIND] = wind_walk_var * np.eye(2)
    return np.r_[x0, 0.0, 0.0], P, Q


def with_velocity_error(x0, P0, Q2, sigma):
    """The 21-state form of an 18-state setup: the velocity-error states (estimation.velocity_error) at zero with
    their stationary prior sigma ``sigma`` [m/s] and no Q2 (their step adds their noise)."""
    n = model.N_STATE_VERR
    P, Q = np.zeros((n, n)), np.zeros((n, n))
    P[:18, :18], Q[:18, :18] = P0, Q2
    P[model.VERR, model.VERR] = sigma**2 * np.eye(3)
    return np.r_[x0, 0.0, 0.0, 0.0], P, Q


def filter_setup(flight: Flight, seed=1, sig_att=SIG_ATT0):
    """Q1 from the IMU noise, a small Q2 for the interpolation error, and x0 ~ N(truth, P0)."""
    rng = np.random.default_rng(seed)
    Q1 = np.diag(np.r_[np.full(3, SIG_ACC**2), np.full(3, SIG_GYRO**2)])
    Q2 = np.diag(np.r_[np.full(3, 1e-6), np.full(4, 1e-10), np.full(3, 1e-6), np.full(3, 1e-12), np.full(3, 1e-14)])
    sig = np.r_[np.full(3, 1.0), np.full(3, 5.0), np.full(3, 0.1), np.full(3, 0.005)]  # vel pos b_A b_g
    x_true = flight.truth[0]
    x0 = x_true.copy()
    idx = np.r_[0:3, 7:16]
    x0[idx] += rng.normal(0.0, 1.0, 12) * sig
    dtheta = rng.normal(0.0, sig_att, 3)
    dq = np.r_[1.0, 0.5 * dtheta]
    e = x_true[model.QUAT]
    x0[model.QUAT] = quat_mul(e, dq / np.linalg.norm(dq))
    P0 = np.zeros((16, 16))
    P0[idx, idx] = sig**2
    ehat = x0[model.QUAT]
    P0[3:7, 3:7] = 0.25 * sig_att**2 * (np.eye(4) - np.outer(ehat, ehat)) + 1e-10 * np.outer(ehat, ehat)
    return x0, P0, Q1, Q2


def quat_mul(a, b):
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return np.array(
        [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ]
    )
