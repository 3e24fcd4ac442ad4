"""Kinematic airplane model of the paper (Chiella et al., eq. 3-9).

Every function is vectorised: a state array of shape (..., n) and an input
array of shape (..., 6) broadcast against each other, so the UKF evaluates the
model on all sigma points at once and the simulator on all its samples.

State (eq. 3-4): ``[u v w e0 e1 e2 e3 x_E y_E z_E b_Ax b_Ay b_Az b_p b_q b_r]`` (n = 16, the paper's),
optionally followed by the horizontal wind ``[w_N w_E]`` (n = 18, beyond the paper): the NED
velocity of the air mass [m/s], a random walk (zero derivative, like the biases of eq. 8), which
makes the pitot's TAS the norm of the *air*-relative velocity (:func:`h_tas`).  u v w stay the
ground velocity in body axes, so every index of the 16-state model keeps its meaning.  The robust
profile's filters append the IMU's velocity error ``[dv_N dv_E dv_D]`` (n = 21,
:mod:`estimation.velocity_error`): zero derivative here, like the biases; its linear Gauss-Markov
dynamics and its part of the position derivative are applied exactly after each forecast.
Input (eq. 5):  ``[A_x,m A_y,m A_z,m p_m q_m r_m]`` (specific force in body FRD
[m/s^2], body rates [rad/s]).  Quaternion scalar first, rotating body -> NED.

Quaternion normalisation policy: the continuous dynamics keep |e| constant, RK4
does not exactly; :func:`rk4_step` renormalises e after every step, and the
filters renormalise the weighted mean of sigma points (a weighted mean of unit
quaternions is not a unit quaternion).
"""

from __future__ import annotations

import numpy as np

from estimation import attitude
from estimation.constants import GRAVITY

try:  # the same function callable from numpy and from the compiled kernels (estimation.fastukf_kernels)
    from numba.extending import register_jitable as kernel_too
except ImportError:  # pragma: no cover - numba is installed in this project's environment
    def kernel_too(f):
        return f
from estimation.measurement_models import linear, nonlinear

N_STATE = 16
N_INPUT = 6
VEL = slice(0, 3)  # u v w, body-axis velocity [m/s]
QUAT = slice(3, 7)  # e0 e1 e2 e3
POS = slice(7, 10)  # x_E y_E z_E, NED [m]
BIAS_ACC = slice(10, 13)  # b_Ax b_Ay b_Az [m/s^2]
BIAS_GYRO = slice(13, 16)  # b_p b_q b_r [rad/s]
STATE_NAMES = (
    "u", "v", "w", "e0", "e1", "e2", "e3", "x_E", "y_E", "z_E",
    "b_Ax", "b_Ay", "b_Az", "b_p", "b_q", "b_r",
)
N_STATE_WIND = 18  # the 16 states + the horizontal wind
WIND = slice(16, 18)  # w_N w_E, NED velocity of the air mass [m/s]
WIND_NAMES = ("w_N", "w_E")
# the robust profile's filters append the IMU's Gauss-Markov velocity error [dv_N dv_E dv_D] [m/s] to the
# 18 states (estimation.velocity_error: it feeds the position, x_E_dot = R v + dv); the results carry the 18
N_STATE_VERR = 21
VERR = slice(18, 21)
VERR_NAMES = ("dv_N", "dv_E", "dv_D")
STATE_SIZES = (N_STATE, N_STATE_WIND, N_STATE_VERR)
# the robust profile's IMM model 2 appends the GPS receiver's horizontal position offset [b_N b_E] [m]
# after the other states (estimation.gps_offset: 18 + 2 = 20, or 21 + 2 = 23 with the velocity error); only
# that model's filter carries it, never a result; always the last two states
N_STATE_OFFSET = 20  # the 18 states + the offset (a run without the velocity error)
OFFSET = slice(-2, None)


def state_names(n: int) -> tuple[str, ...]:
    """Names of the n states (16: the paper's, 18: with the wind, 21: and the velocity error)."""
    if n not in STATE_SIZES:
        raise ValueError(f"the state has {N_STATE}, {N_STATE_WIND} or {N_STATE_VERR} components, got {n}")
    return STATE_NAMES + (WIND_NAMES if n >= N_STATE_WIND else ()) + (VERR_NAMES if n == N_STATE_VERR else ())


def has_velocity_error(x: np.ndarray) -> bool:
    """True for states (..., 21) that carry the velocity error, and (..., 23): the IMM's model 2 with its offsets."""
    return np.shape(x)[-1] in (N_STATE_VERR, N_STATE_VERR + 2)


def has_wind(x: np.ndarray) -> bool:
    """True for states (..., 18) that carry the wind, and the longer ones built on them (the velocity error, the
    IMM's model 2 with its GPS offsets)."""
    return np.shape(x)[-1] >= N_STATE_WIND
INPUT_NAMES = ("A_x", "A_y", "A_z", "p", "q", "r")


@kernel_too
def rotation_entries(e0, e1, e2, e3):
    """The 9 entries of R_B^NED(e) (Beard & McLain), row by row, of a unit quaternion's components: scalars or
    arrays alike (numpy evaluates them on arrays, the compiled kernels on each sigma point)."""
    a, b, c, d = e0 * e0, e1 * e1, e2 * e2, e3 * e3  # shared products: fewer numpy calls on arrays
    ad_m, ad_p, bc_m, bc_p = a - d, a + d, b - c, b + c
    e12, e03, e13, e02, e23, e01 = e1 * e2, e0 * e3, e1 * e3, e0 * e2, e2 * e3, e0 * e1
    return (ad_m + bc_m, 2.0 * (e12 - e03), 2.0 * (e13 + e02),
            2.0 * (e12 + e03), ad_m - bc_m, 2.0 * (e23 - e01),
            2.0 * (e13 - e02), 2.0 * (e23 + e01), ad_p - bc_p)


@kernel_too
def derivative_terms(u, v, w, e0, e1, e2, e3, ax, ay, az, p, q, r, g):
    """x_dot rows 1-10 of eq. (7) from the velocity, the quaternion and the bias-corrected inputs
    [A_x A_y A_z p q r] (scalars or arrays alike): the one definition of the dynamics, evaluated by
    :func:`state_derivative` (numpy) and by the compiled forecast (estimation.fastukf_kernels).

    Gravity in body axes is R^T [0 0 g], the third row of R_B^NED times g.  The paper's eq. (7) prints the
    first row's gravity term as -2g(e1 e3 - e0 e2); R^T [0 0 g] gives +2g(e1 e3 - e0 e2) (corrected here,
    and only here)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_entries(e0, e1, e2, e3)
    return (r * v - q * w + g * r20 + ax,  # eq. (7) rows 1-3: body-axis kinematics, gravity, specific force
            -r * u + p * w + g * r21 + ay,
            q * u - p * v + g * r22 + az,
            -0.5 * (p * e1 + q * e2 + r * e3),  # rows 4-7: e_dot = 1/2 Omega(omega) e
            0.5 * (p * e0 + r * e2 - q * e3),
            0.5 * (q * e0 - r * e1 + p * e3),
            0.5 * (r * e0 + q * e1 - p * e2),
            r00 * u + r01 * v + r02 * w,  # rows 8-10: R_B^NED [u v w]
            r10 * u + r11 * v + r12 * w,
            r20 * u + r21 * v + r22 * w)


def rotation_body_to_ned(e: np.ndarray) -> np.ndarray:
    """R_B^NED(e) (Beard & McLain), shape (..., 3, 3), for unit quaternions e (..., 4)."""
    e0, e1, e2, e3 = np.moveaxis(np.asarray(e, dtype=float), -1, 0)
    return np.stack(np.broadcast_arrays(*rotation_entries(e0, e1, e2, e3)), axis=-1).reshape(np.shape(e0) + (3, 3))


def gravity_body(e: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Gravity in body axes, R^T [0 0 g] (the gravity column of eq. 7, sign-corrected: :func:`derivative_terms`)."""
    e0, e1, e2, e3 = np.moveaxis(np.asarray(e, dtype=float), -1, 0)
    return g * np.stack(rotation_entries(e0, e1, e2, e3)[6:], axis=-1)


def quaternion_derivative(e: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """e_dot = 1/2 Omega(omega) e, eq. (7) rows 4-7; omega = [p q r] (..., 3)."""
    e0, e1, e2, e3 = np.moveaxis(e, -1, 0)
    p, q, r = np.moveaxis(omega, -1, 0)
    return 0.5 * np.stack(
        [
            -(p * e1 + q * e2 + r * e3),
            p * e0 + r * e2 - q * e3,
            q * e0 - r * e1 + p * e3,
            r * e0 + q * e1 - p * e2,
        ],
        axis=-1,
    )


def state_derivative(
    x: np.ndarray, u_m: np.ndarray, w1: np.ndarray | None = None, g: float = GRAVITY
) -> np.ndarray:
    """x_dot of eq. (7)-(8) without the additive noise w_2 (:func:`derivative_terms` on arrays).

    The inputs are corrected for the estimated biases and the input noise w1
    (paper: ``r = r_m - b_r - w_r``).  Shapes broadcast: x (..., n), u_m (..., 6),
    w1 (..., 6) or None; the bias rows (eq. 8: random walks) and the wind rows of an
    18-state x have zero derivative.
    """
    x = np.asarray(x, dtype=float)
    corrected = np.asarray(u_m, dtype=float) - x[..., 10:16]
    if w1 is not None:
        corrected = corrected - w1
    shape = np.broadcast_shapes(x.shape[:-1], corrected.shape[:-1])
    xdot = np.zeros(shape + (x.shape[-1],))
    terms = derivative_terms(*np.moveaxis(x[..., :7], -1, 0), *np.moveaxis(corrected, -1, 0), g)
    for i, t in enumerate(terms):
        xdot[..., i] = t
    return xdot


def rk4_step(
    x: np.ndarray,
    u_start: np.ndarray,
    u_end: np.ndarray,
    dt: float,
    w1: np.ndarray | None = None,
    g: float = GRAVITY,
) -> np.ndarray:
    """Discretise eq. (7)-(8) over [t, t + dt] by RK4 (dt may be negative: eq. 15).

    The input is interpolated linearly from ``u_start`` (at t) to ``u_end`` (at
    t + dt); a zero-order hold costs degrees of attitude in fast rolls.  For the
    backward filter pass dt < 0 with ``u_start`` at the later and ``u_end`` at the
    earlier instant.  The quaternion is renormalised after the step.
    """
    u_mid = 0.5 * (u_start + u_end)
    k1 = state_derivative(x, u_start, w1, g)
    k2 = state_derivative(x + 0.5 * dt * k1, u_mid, w1, g)
    k3 = state_derivative(x + 0.5 * dt * k2, u_mid, w1, g)
    k4 = state_derivative(x + dt * k3, u_end, w1, g)
    return attitude.normalize(x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), QUAT)


# ---- measurement functions, eq. (9): each maps x (..., n) to y (..., m) ----


def _tas(x: np.ndarray) -> np.ndarray:
    """Pitot true airspeed: |V| (eq. 9, the paper: no wind) or, with the wind states,
    |V - R^T [w_N, w_E, 0]| (the air-relative velocity in body axes; the vertical wind is
    zero-mean and left in the noise); with the velocity-error states the true ground velocity is
    V + R^T dv (the IMU-integrated V errs by -dv, estimation.velocity_error): |V - R^T [w_N - dv_N,
    w_E - dv_E, -dv_D]|.  R = R_B^NED of the (not renormalised) quaternion."""
    vel = x[..., VEL]
    if has_wind(x):
        r = rotation_body_to_ned(x[..., QUAT])  # body -> NED; R^T w = w_N R[0, :] + w_E R[1, :]
        wn, we = x[..., 16:17], x[..., 17:18]
        if has_velocity_error(x):
            wn, we = wn - x[..., 18:19], we - x[..., 19:20]
            vel = vel + x[..., 20:21] * r[..., 2, :]
        vel = vel - wn * r[..., 0, :] - we * r[..., 1, :]
    return np.linalg.norm(vel, axis=-1, keepdims=True)


# eq. (9): the measurement models, declared (estimation.measurement_models): linear selections of states, or the
# named nonlinear TAS (compiled twin: estimation.fastukf_kernels._tas)
h_quaternion = linear("quaternion", range(QUAT.start, QUAT.stop), quaternion=True, doc="AHRS attitude e_m")
h_tas = nonlinear("tas", _tas, 1, doc=_tas.__doc__)
h_gps = linear("gps", (POS.start, POS.start + 1), doc="GPS horizontal position [x_E, y_E]")
h_baro = linear("baro", (POS.start + 2,), (-1.0,), doc="barometric altitude H = -z_E")
h_camera = linear("camera", (POS.start, POS.start + 1),
                  doc="camera gate fix [x_E,g, y_E,g]: the CG's horizontal position at the passage")


def euler_to_quaternion(roll, pitch, yaw) -> np.ndarray:
    """ZYX (yaw-pitch-roll) Euler angles [rad] -> scalar-first quaternion (..., 4)."""
    cr, sr = np.cos(0.5 * np.asarray(roll)), np.sin(0.5 * np.asarray(roll))
    cp, sp = np.cos(0.5 * np.asarray(pitch)), np.sin(0.5 * np.asarray(pitch))
    cy, sy = np.cos(0.5 * np.asarray(yaw)), np.sin(0.5 * np.asarray(yaw))
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quaternion_to_euler(e: np.ndarray) -> np.ndarray:
    """Scalar-first quaternion (..., 4) -> [roll, pitch, yaw] (..., 3), ZYX convention."""
    e0, e1, e2, e3 = np.moveaxis(np.asarray(e, dtype=float), -1, 0)
    roll = np.arctan2(2.0 * (e0 * e1 + e2 * e3), e0 * e0 + e3 * e3 - e1 * e1 - e2 * e2)
    pitch = np.arcsin(np.clip(2.0 * (e0 * e2 - e1 * e3), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (e0 * e3 + e1 * e2), e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3)
    return np.stack([roll, pitch, yaw], axis=-1)
