"""Guards of the frame and sign conventions of estimation/model.py (paper eq. 7-9)."""

import numpy as np
from scipy.spatial.transform import Rotation

from estimation import model


def _random_states(rng, n):
    x = np.zeros((n, model.N_STATE))
    x[:, model.VEL] = rng.normal([80, 0, 3], [10, 2, 2], size=(n, 3))
    x[:, model.QUAT] = Rotation.random(n, random_state=rng).as_quat(scalar_first=True)
    x[:, model.POS] = rng.normal(0, 100, size=(n, 3))
    return x


def test_rotation_matches_scipy_for_scalar_first_body_to_ned():
    rng = np.random.default_rng(1)
    rot = Rotation.random(50, random_state=rng)
    r = model.rotation_body_to_ned(rot.as_quat(scalar_first=True))
    np.testing.assert_allclose(r, rot.as_matrix(), atol=1e-12)


def test_gravity_body_is_transpose_rotation_of_down_gravity():
    rng = np.random.default_rng(2)
    e = Rotation.random(20, random_state=rng).as_quat(scalar_first=True)
    expected = np.einsum("nji,j->ni", model.rotation_body_to_ned(e), [0, 0, model.GRAVITY])
    np.testing.assert_allclose(model.gravity_body(e), expected, atol=1e-12)


def test_pitch_up_gravity_decelerates_forward_speed():
    # eq. (7) row 1 printed with the wrong sign: nose up must give u_dot = -g sin(theta)
    e = model.euler_to_quaternion(0.0, np.radians(30.0), 0.0)
    x = np.zeros(16)
    x[model.QUAT] = e
    xdot = model.state_derivative(x, np.zeros(6))
    assert np.isclose(xdot[0], -model.GRAVITY * np.sin(np.radians(30.0)))


def test_euler_round_trip_and_scipy_agreement():
    rng = np.random.default_rng(3)
    eul = np.column_stack([rng.uniform(-3, 3, 100), rng.uniform(-1.5, 1.5, 100), rng.uniform(-3, 3, 100)])
    q = model.euler_to_quaternion(eul[:, 0], eul[:, 1], eul[:, 2])
    ref = Rotation.from_euler("ZYX", eul[:, ::-1]).as_quat(scalar_first=True)
    np.testing.assert_allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(model.quaternion_to_euler(q), eul, atol=1e-9)


def test_vectorised_derivative_equals_per_state_evaluation():
    rng = np.random.default_rng(4)
    x = _random_states(rng, 33)
    u = rng.normal(0, 5, size=(33, 6))
    batch = model.state_derivative(x, u)
    single = np.stack([model.state_derivative(x[i], u[i]) for i in range(33)])
    np.testing.assert_allclose(batch, single, atol=1e-12)


def test_rk4_forward_then_backward_returns_to_start():
    rng = np.random.default_rng(5)
    x0 = _random_states(rng, 1)[0]
    t = np.arange(51) * 0.02  # smooth race-like inputs: 4 g pull, 1 rad/s roll oscillation
    us = np.column_stack([2 + 0 * t, 0 * t, -40 + 5 * np.sin(t), np.sin(3 * t), 0.5 + 0 * t, 0.1 * np.cos(t)])
    x = x0.copy()
    for k in range(50):
        x = model.rk4_step(x, us[k], us[k + 1], 0.02)
    for k in range(50, 0, -1):
        x = model.rk4_step(x, us[k], us[k - 1], -0.02)
    np.testing.assert_allclose(x, x0, atol=1e-6)


def test_measurement_functions_shapes_and_values():
    x = np.zeros((7, 16))
    x[:, 0:3] = [3.0, 4.0, 0.0]
    x[:, 7:10] = [10.0, -5.0, -20.0]
    x[:, 3] = 1.0
    assert model.h_tas(x).shape == (7, 1) and np.allclose(model.h_tas(x), 5.0)
    assert np.allclose(model.h_gps(x), [10.0, -5.0])
    assert np.allclose(model.h_baro(x), 20.0)
    assert np.allclose(model.h_quaternion(x), [1, 0, 0, 0])
    assert np.allclose(model.h_camera(x), model.h_gps(x))
