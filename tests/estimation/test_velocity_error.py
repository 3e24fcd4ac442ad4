"""The IMU's Gauss-Markov velocity error as states (estimation.velocity_error; issues 13, 17, 18).

Maths: the step is the exact discretisation (one step of T equals many small ones, either direction; the dead
reckoned position variance is the integrated process's).  Behaviour: on a synthetic flight whose true ground
velocity differs from the IMU-integrated one by a Gauss-Markov error (the model's own world), camera fixes
during a GPS gap correct the velocity through the states, so the path after the fixes drifts less than with
the position random walk that stood in for the error before (same long-time growth, no short-time smoothness).
"""

import numpy as np
import pytest

from estimation import measurements as ms
from estimation import model, velocity_error
from estimation.filters import FilterConfig, run_filter
from estimation.velocity_error import VelocityError
from tests.support import est_flight as ef

VE = VelocityError(0.8, 3.0)  # the specs' sigma 2 s V at 80 m/s, tau = the manoeuvre time


def _pair():
    x = np.zeros(model.N_STATE_VERR)
    x[model.VERR] = [0.5, -0.3, 0.2]
    P = np.eye(model.N_STATE_VERR) * 0.1
    P[model.VERR, model.VERR] = VE.variance * np.eye(3)
    return x, P


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_one_step_equals_many_small_steps_either_way_in_time(sign):
    x1, P1 = velocity_error.propagate(*_pair(), sign * 2.0, VE)
    x, P = _pair()
    for _ in range(2000):
        x, P = velocity_error.propagate(x, P, sign * 1e-3, VE)
    np.testing.assert_allclose(x, x1, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P, P1, rtol=1e-9, atol=1e-12)
    # the mean: dv decays, the position moves by its integral (backward: minus it)
    phi = np.exp(-2.0 / VE.tau)
    np.testing.assert_allclose(x1[model.VERR], phi * _pair()[0][model.VERR])
    np.testing.assert_allclose(x1[model.POS], sign * VE.tau * (1 - phi) * _pair()[0][model.VERR])
    assert np.all(np.linalg.eigvalsh(P1) > 0)


def test_tiny_steps_keep_the_step_noise_positive_definite():
    for dt in (1e-9, 1e-6, 1e-3, 0.02, 5.0):
        _, a, qpp, qpv, qvv = velocity_error.step_terms(dt, VE.tau, VE.variance)
        assert qpp > 0 and qvv > 0 and qpp * qvv > qpv**2
        if dt < 0.1:  # q dt^3 / 3, q = 2 sigma^2 / tau
            np.testing.assert_allclose(qpp, 2 * VE.variance * dt**3 / (3 * VE.tau), rtol=0.01)


def test_dead_reckoned_position_variance_is_the_integrated_process():
    x, P = _pair()
    P[model.POS, model.POS] = 0.0
    for _ in range(1500):
        x, P = velocity_error.propagate(x, P, 0.02, VE)
    np.testing.assert_allclose(np.diag(P)[model.POS], velocity_error.position_variance(30.0, VE), rtol=1e-9)


def test_a_run_refuses_states_without_their_model_and_a_model_without_states():
    f = ef.make_flight(1.0, seed=1)
    x0, P0, Q1, Q2 = ef.filter_setup(f)
    x18, P18, Q18 = ef.with_wind_states(x0, P0, Q2, 3.0)
    x21, P21, Q21 = ef.with_velocity_error(x18, P18, Q18, VE.sigma)
    with pytest.raises(ValueError, match="velocity_error"):
        run_filter(f.t_u, f.u, [], x21, P21, Q1, Q21)
    with pytest.raises(ValueError, match="21-state"):
        run_filter(f.t_u, f.u, [], x18, P18, Q1, Q18, config=FilterConfig(velocity_error=(VE.sigma, VE.tau)))


GPS_UNTIL, FIXES, END = 4.0, (6.0, 7.0, 8.0), 12.0  # s: GPS, then a gap with three camera fixes 1 s apart


def _gm_world(seed):
    """The synthetic flight with a true Gauss-Markov velocity error dv (drawn at the IMU rate from VE): the IMU
    measures the kinematics of the path without it, the true ground velocity is that path's plus dv, and every
    sensor of position and airspeed sees the truth."""
    f = ef.make_flight(END, seed=seed, wind=(3.0, -4.0))
    rng = np.random.default_rng(100 + seed)
    dt = 0.02
    phi = np.exp(-dt / VE.tau)
    dv = np.empty((len(f.t_u), 3))
    dv[0] = rng.normal(0.0, VE.sigma, 3)
    for k in range(1, len(f.t_u)):
        dv[k] = phi * dv[k - 1] + rng.normal(0.0, VE.sigma * np.sqrt(1 - phi**2), 3)
    offset = np.vstack([np.zeros(3), np.cumsum(0.5 * (dv[1:] + dv[:-1]) * dt, axis=0)])
    pos = f.truth[:, model.POS] + offset
    R = model.rotation_body_to_ned(f.truth[:, model.QUAT])
    v_ned = np.einsum("kij,kj->ki", R, f.truth[:, model.VEL]) + dv
    air = np.einsum("kji,kj->ki", R, v_ned - np.r_[f.wind, 0.0])
    tas = np.linalg.norm(air, axis=1) + rng.normal(0.0, ef.SIG_TAS, len(f.t_u))
    baro = -pos[:, 2] + rng.normal(0.0, ef.SIG_BARO, len(f.t_u))
    g = f.t_gps < GPS_UNTIL
    gps = np.column_stack([np.interp(f.t_gps[g], f.t_u, pos[:, i]) for i in range(2)])
    gps += rng.normal(0.0, ef.SIG_GPS, gps.shape)
    tf = np.array(FIXES)
    fix = np.column_stack([np.interp(tf, f.t_u, pos[:, i]) for i in range(2)]) + rng.normal(0.0, 0.3, (3, 2))
    streams = [ms.ahrs_stream(f.t_u, f.euler, ef.SIG_EULER), ms.tas_stream(f.t_u, tas, ef.SIG_TAS),
               ms.baro_stream(f.t_u, baro, ef.SIG_BARO), ms.gps_stream(f.t_gps[g], gps, ef.SIG_GPS),
               ms.camera_stream(tf, fix, 0.09 * np.eye(2))]
    return f, streams, pos, v_ned


def _errors(f, res, pos, v_ned):
    """Horizontal position error over the dead reckoning after the last fix (rms), ground-velocity error just
    after it."""
    x = res.x
    vel = np.einsum("kij,kj->ki", model.rotation_body_to_ned(x[:, model.QUAT]), x[:, model.VEL])
    if x.shape[1] == model.N_STATE_VERR:
        vel = vel + x[:, model.VERR]  # the true ground velocity is R V + dv
    after = (res.time > FIXES[-1] + 0.5) & (res.time <= END)
    p_err = np.linalg.norm(x[after, 7:9] - np.array([np.interp(res.time[after], f.t_u, pos[:, i])
                                                     for i in range(2)]).T, axis=1)
    k = int(np.searchsorted(res.time, FIXES[-1] + 0.1))
    v_err = np.linalg.norm(vel[k, :2] - [np.interp(res.time[k], f.t_u, v_ned[:, i]) for i in range(2)])
    return np.sqrt(np.mean(p_err**2)), v_err


def test_camera_fixes_correct_the_velocity_error_which_a_position_walk_cannot():
    """Against the 18-state filter with the position walk 2 sigma^2 tau (the stand-in it replaces), over four
    draws of the error: the fixes leave a smaller velocity error and the path after them drifts less."""
    walk, states = [], []
    for seed in range(4):
        f, streams, pos, v_ned = _gm_world(seed)
        x0, P0, Q1, Q2 = ef.filter_setup(f, seed=seed)
        x0[model.POS] = pos[0] + np.random.default_rng(seed).normal(0.0, 1.0, 3)
        x18, P18, Q18 = ef.with_wind_states(x0, P0, Q2, wind_sigma=6.0, wind_walk_var=1e-4)
        Q18[model.POS, model.POS] += 2.0 * VE.variance * VE.tau * 0.02 * np.eye(3)  # the old position walk
        cfg = dict(gate_sigma=5.0, gate_exempt=("camera",))
        walk.append(_errors(f, run_filter(f.t_u, f.u, streams, x18, P18, Q1, Q18,
                                          config=FilterConfig(Q2=Q18, **cfg)), pos, v_ned))
        x21, P21, Q21 = ef.with_velocity_error(*ef.with_wind_states(x0, P0, Q2, 6.0, 1e-4), VE.sigma)
        states.append(_errors(f, run_filter(f.t_u, f.u, streams, x21, P21, Q1, Q21,
                                            config=FilterConfig(Q2=Q21, velocity_error=(VE.sigma, VE.tau), **cfg)),
                              pos, v_ned))
    walk, states = np.array(walk), np.array(states)
    rms = lambda a: np.sqrt(np.mean(a**2))  # noqa: E731
    # measured: 0.61 and 0.64 of the walk's (0.69 against 1.13 m/s, 1.75 against 2.74 m); 0.8 is the bar
    assert rms(states[:, 1]) < 0.8 * rms(walk[:, 1]), (states, walk)  # the velocity is corrected
    assert rms(states[:, 0]) < 0.8 * rms(walk[:, 0]), (states, walk)  # the path after the fixes drifts less
