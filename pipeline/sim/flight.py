"""Wind and attitude of the simulated airplane: coordinated flight along the true path.

Given the path's ground velocity V and acceleration a (NED) and the wind W:

* the air-relative velocity V_a = V - W defines the wind axes (x_w along V_a);
* the specific force f = a - g (g = [0, 0, g] NED) minus its component along
  x_w is the lift, along body -z: z_w = -f_perp / |f_perp| (coordinated flight);
* the body axes are the wind axes turned by the sideslip beta and the angle of
  attack alpha (alpha grows with the lift load factor and falls with speed^2),
  so w != 0 and the specific force has its thrust-minus-drag part along body x;
* body rates from the quaternion's derivative, omega = 2 conj(e) (x) e_dot
  (central difference of the analytic attitude, h = 1e-4 s);
* the state's u v w is the *ground* velocity in body axes, R^T V, as eq. (7)
  integrates it; the specific force in body axes is R^T (a - g).

Everything is a function of time, evaluable at any stamp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from estimation import attitude, model
from estimation.constants import GRAVITY as G0
from pipeline.errors import RacepathError
from pipeline.sim.scenario import TrajectoryConfig, WindConfig
from pipeline.sim.trajectory import Trajectory

N_SINES = 6  # sinusoids per gust / sideslip component
DIFF_STEP = 1e-4  # s, central difference of the attitude for the body rates
MIN_LIFT = 0.2 * G0  # below this the lift direction (and the roll) is undefined


@dataclass(frozen=True)
class SumOfSines:
    """A smooth random signal: sum_i amp_i sin(2 pi t / period_i + phase_i) per component."""

    amplitude: np.ndarray  # (m, N_SINES)
    period: np.ndarray  # (m, N_SINES)
    phase: np.ndarray  # (m, N_SINES)

    @classmethod
    def random(cls, rng, std: np.ndarray, period_min: float, period_max: float) -> SumOfSines:
        std = np.asarray(std, float)
        m = std.size
        period = np.exp(rng.uniform(np.log(period_min), np.log(period_max), (m, N_SINES)))
        weights = rng.uniform(0.5, 1.0, (m, N_SINES))
        # sum of sines with random phase has variance sum(amp^2)/2 -> scale to std
        amplitude = weights * (std[:, None] * np.sqrt(2.0) / np.linalg.norm(weights, axis=1, keepdims=True))
        phase = rng.uniform(0.0, 2.0 * np.pi, (m, N_SINES))
        return cls(amplitude, period, phase)

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, float)[..., None, None]
        return np.sum(self.amplitude * np.sin(2.0 * np.pi * t / self.period + self.phase), axis=-1)


@dataclass(frozen=True)
class Wind:
    steady: np.ndarray  # (3,) NED [m/s]
    gusts: SumOfSines

    @classmethod
    def random(cls, cfg: WindConfig, rng) -> Wind:
        std = np.array([cfg.gust_std, cfg.gust_std, cfg.gust_vertical_std])
        return cls(np.asarray(cfg.steady, float), SumOfSines.random(rng, std, cfg.gust_period_min, cfg.gust_period_max))

    def velocity(self, t) -> np.ndarray:
        """Air velocity over ground, NED (..., 3)."""
        return self.steady + self.gusts(t)


@dataclass(frozen=True)
class FlightModel:
    trajectory: Trajectory
    wind: Wind
    sideslip: SumOfSines  # (1,) component [rad]
    cfg: TrajectoryConfig

    @classmethod
    def build(cls, trajectory: Trajectory, wind: Wind, cfg: TrajectoryConfig, rng) -> FlightModel:
        beta = SumOfSines.random(rng, np.array([np.radians(cfg.sideslip) / np.sqrt(2.0)]), 1.5, 8.0)
        return cls(trajectory, wind, beta, cfg)

    def _angles_and_rotation(self, t: np.ndarray):
        vel = self.trajectory.velocity(t)
        acc = self.trajectory.acceleration(t)
        v_air = vel - self.wind.velocity(t)
        tas = np.linalg.norm(v_air, axis=-1)
        x_w = v_air / tas[..., None]
        f = acc - np.array([0.0, 0.0, G0])
        f_perp = f - np.sum(f * x_w, axis=-1, keepdims=True) * x_w
        lift = np.linalg.norm(f_perp, axis=-1)
        if np.any(lift < MIN_LIFT):
            k = int(np.argmin(lift))
            raise RacepathError(
                f"simulated path near-ballistic at t = {float(t.flat[k]):.2f} s (lift {lift.flat[k]:.2f} m/s^2)"
            )
        z_w = -f_perp / lift[..., None]
        y_w = np.cross(z_w, x_w)
        r_wind = np.stack([x_w, y_w, z_w], axis=-1)  # columns: wind axes in NED
        load = lift / G0
        alpha = np.radians(self.cfg.alpha_1g + self.cfg.alpha_per_g * (load - 1.0)) * (self.cfg.speed / tas) ** 2
        beta = self.sideslip(t)[..., 0]
        ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
        c_bw = np.empty(np.shape(t) + (3, 3))  # wind -> body
        c_bw[..., 0, :] = np.stack([ca * cb, -ca * sb, -sa], axis=-1)
        c_bw[..., 1, :] = np.stack([sb, cb, np.zeros_like(sb)], axis=-1)
        c_bw[..., 2, :] = np.stack([sa * cb, -sa * sb, ca], axis=-1)
        r_nb = r_wind @ np.swapaxes(c_bw, -1, -2)  # body -> NED
        return r_nb, vel, acc, v_air, tas, alpha, beta, load

    def quaternion(self, t: np.ndarray) -> np.ndarray:
        r_nb = self._angles_and_rotation(t)[0]
        return Rotation.from_matrix(r_nb.reshape(-1, 3, 3)).as_quat(scalar_first=True).reshape(np.shape(t) + (4,))

    def evaluate(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Every true quantity at the times t (n,): states, body rates, specific force, air data."""
        t = np.asarray(t, float)
        r_nb, vel, acc, v_air, tas, alpha, beta, load = self._angles_and_rotation(t)
        e = _continuous(Rotation.from_matrix(r_nb).as_quat(scalar_first=True))
        e_plus = attitude.align(self.quaternion(t + DIFF_STEP), e)
        e_minus = attitude.align(self.quaternion(t - DIFF_STEP), e)
        e_dot = (e_plus - e_minus) / (2.0 * DIFF_STEP)
        omega = 2.0 * _quat_mul(_conj(e), e_dot)[:, 1:]  # omega = 2 conj(e) (x) e_dot
        rot = model.rotation_body_to_ned(e)
        uvw = np.einsum("nji,nj->ni", rot, vel)  # R^T V_ground
        f_body = np.einsum("nji,nj->ni", rot, acc - np.array([0.0, 0.0, G0]))  # R^T (a - g)
        return {
            "time": t,
            "position": self.trajectory.position(t),
            "velocity": vel,
            "acceleration": acc,
            "quaternion": e,
            "uvw": uvw,
            "omega": omega,
            "specific_force": f_body,
            "wind": vel - v_air,
            "tas": tas,
            "alpha": alpha,
            "beta": beta,
            "load": load,
        }


def _conj(e: np.ndarray) -> np.ndarray:
    return e * np.array([1.0, -1.0, -1.0, -1.0])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of scalar-first quaternions (..., 4)."""
    a0, a1, a2, a3 = np.moveaxis(a, -1, 0)
    b0, b1, b2, b3 = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ],
        axis=-1,
    )


def _continuous(e: np.ndarray) -> np.ndarray:
    """Choose the sign of each quaternion so the sequence has no jumps (e0 >= 0 at the start)."""
    flips = np.sum(e[1:] * e[:-1], axis=-1) < 0.0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
    e = e * sign[:, None]
    return -e if e[0, 0] < 0.0 else e
