"""Keyframes of Smoother 4: every GPS/camera stamp is one, no gap exceeds 1/rate, the IMU sub-steps tile them."""

import numpy as np
import pytest

from estimation.graph.keyframes import MERGE_TOL, imu_steps, keyframe_times, nearest_keyframe
from estimation.graph.smoother import GraphConfig


def test_keyframes_hold_every_anchor_and_no_gap_exceeds_one_over_the_rate():
    rng = np.random.default_rng(3)
    anchors = np.sort(rng.uniform(0.0, 20.0, 60))
    kf = keyframe_times(0.0, 20.0, anchors, rate=10.0)
    assert kf[0] == 0.0 and kf[-1] == 20.0 and np.all(np.diff(kf) > 0)
    assert np.diff(kf).max() <= 0.1 + 1e-12
    assert np.abs(kf[nearest_keyframe(kf, anchors)] - anchors).max() <= MERGE_TOL


def test_imu_steps_tile_the_keyframe_intervals_and_integrate_a_linear_input_exactly():
    t_u = np.arange(0.0, 5.0 + 1e-9, 0.02)
    u = np.column_stack([np.sin(t_u), 2.0 * t_u + 1.0, *np.zeros((4, len(t_u)))])
    kf = keyframe_times(t_u[0], t_u[-1], np.array([0.507, 1.3333, 2.9]), rate=10.0)
    s = imu_steps(t_u, u, kf)
    np.testing.assert_allclose(np.bincount(s.interval, weights=s.dt, minlength=len(kf) - 1), np.diff(kf), atol=1e-12)
    assert np.all(np.diff(s.interval) >= 0)
    # the midpoint rule integrates the piecewise-linear input exactly: int (2t + 1) dt over [0, 5] = 30
    assert np.sum(s.u[:, 1] * s.dt) == pytest.approx(30.0, abs=1e-9)


def test_graph_config_refuses_an_unknown_kernel():
    with pytest.raises(ValueError, match="kernel"):
        GraphConfig(kernel="tukey-ish")


def test_hermite_output_follows_a_turn_far_closer_than_the_chord():
    """A 9 g turn at 90 m/s sampled at 10 Hz: the Hermite curve through positions and velocities stays
    within millimetres of the circle, where the chord cuts it by ~r (1 - cos(dtheta / 2)) ~ 0.11 m."""
    from estimation.graph.dense import hermite

    v, a = 90.0, 9 * 9.81
    r, w = v**2 / a, a / v
    t_k = np.arange(0.0, 2.0 + 1e-9, 0.1)
    t = np.linspace(0.0, 2.0, 2001)
    circle = lambda s: r * np.column_stack([np.sin(w * s), 1 - np.cos(w * s)])  # noqa: E731
    vel = v * np.column_stack([np.cos(w * t_k), np.sin(w * t_k)])
    err = np.linalg.norm(hermite(t_k, circle(t_k), vel, t) - circle(t), axis=1).max()
    chord = np.linalg.norm(np.column_stack([np.interp(t, t_k, circle(t_k)[:, i]) for i in range(2)]) - circle(t),
                           axis=1).max()
    assert chord > 0.1 and err < 0.01 * chord


@pytest.mark.parametrize("rate", [50.0, 100.0])
def test_imu_factors_follow_a_9g_turn_without_the_half_step_rotation_lag(rate):
    """A level 9 g turn at 80 m/s (yaw rate a / v = 1.1 rad/s, constant body specific force), noise-free IMU,
    sub-steps of imu_steps, the CombinedImuFactor of add_imu_factors: after 1 s the predicted velocity and
    position stay within 1 cm/s and 1 cm of the circle.  GTSAM's start-of-step rotation alone (the raw
    midpoint values) left 0.92 m/s at 50 Hz and 0.46 m/s at 100 Hz (measured on the old code)."""
    import gtsam

    from estimation.constants import GRAVITY
    from estimation.graph.factors import add_imu_factors, imu_params

    v, w, T = 80.0, 1.1, 1.0
    t_u = np.arange(0.0, T + 1e-9, 1.0 / rate)
    u = np.tile(np.r_[0.0, v * w, -GRAVITY, 0.0, 0.0, w], (len(t_u), 1))
    graph = gtsam.NonlinearFactorGraph()
    add_imu_factors(graph, imu_params(0.1, 0.003, 1.0 / rate, 2e-4, 5e-9, 1e-3), imu_steps(t_u, u, np.array([0.0, T])),
                    2, gtsam.imuBias.ConstantBias())
    pim = graph.at(0).preintegratedMeasurements()
    pred = pim.predict(gtsam.NavState(gtsam.Rot3(), np.zeros(3), np.array([v, 0.0, 0.0])), gtsam.imuBias.ConstantBias())
    vel = v * np.array([np.cos(w * T), np.sin(w * T), 0.0])
    pos = v / w * np.array([np.sin(w * T), 1.0 - np.cos(w * T), 0.0])
    assert np.linalg.norm(pred.velocity() - vel) < 0.01
    assert np.linalg.norm(pred.position() - pos) < 0.01
