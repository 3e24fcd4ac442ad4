"""Passage timing from the looming of a gate, on exact synthetic geometry through vision.camera."""

import dataclasses
import warnings

import numpy as np
import pytest

from vision.camera import Camera
from vision.geometry import View, rotation_from_euler
from vision.timing import FitRejected, bearings_model, fit_passage, lever_arm_correction

WIDTH = 14.0
FPS = 30.0
F_PX = Camera.default().K[0, 0]


def _project_bearings(t, camera, speed, t_cam, lateral, roll, pitch, yaw, rng, noise_px):
    """Pixels of both pylons' mid-height points seen from a camera flying north at constant speed
    (pixel noise added), then back to level-frame azimuths through View: the full measurement chain."""
    pylons = np.array([[0.0, -WIDTH / 2, -12.0], [0.0, WIDTH / 2, -12.0]])
    r_cn = rotation_from_euler(roll, pitch, yaw) @ camera.rotation
    az = np.empty((len(t), 2))
    for i, ti in enumerate(t):
        centre = np.array([speed * (ti - t_cam), lateral, -10.0])
        pix, ok = camera.project_camera((pylons - centre) @ r_cn)
        assert ok.all()
        pix = pix + rng.normal(0.0, noise_px, pix.shape)
        rays, _ = View(camera, r_cn).rays(pix)
        az[i] = np.arctan2(rays[:, 1], rays[:, 0])
    return az


@pytest.mark.parametrize("roll", [0.0, 0.6, np.pi / 2])  # wings level, banked, knife-edge
def test_crossing_time_within_three_sigma_and_a_millisecond_through_the_fisheye(roll):
    rng = np.random.default_rng(3)
    cam = Camera.default()
    t_cam, speed, lateral = 5.01234, 88.0, 2.5
    t = np.arange(4.3, 4.96, 1.0 / FPS)  # last frame ~4.5 m before the gate line
    az = _project_bearings(t, cam, speed, t_cam, lateral, roll, 0.05, 0.0, rng, 0.5)
    fit = fit_passage(t, az, WIDTH, 0.5 / F_PX, psi=np.zeros_like(t))
    assert abs(fit.t_cross - t_cam) < 3.0 * fit.sigma_t + 1e-6
    assert abs(fit.t_cross - t_cam) < 1e-3  # 9 cm at 88 m/s: far inside the 10 ms goal
    assert abs(fit.lateral - lateral) < 3.0 * fit.sigma_lateral + 1e-3
    assert abs(fit.speed - speed) / speed < 0.01


def test_unknown_heading_is_fitted_and_a_constant_scale_error_does_not_move_the_crossing():
    rng = np.random.default_rng(4)
    t_c, v, y = 2.0, 95.0, -1.5
    t = np.arange(1.3, 1.95, 1.0 / FPS)
    beta = bearings_model(np.array([t_c, v, y, 3.0, 0.08, 0.05]), t, WIDTH, None)
    beta += rng.normal(0.0, 1.0 / F_PX, beta.shape)
    fit = fit_passage(t, beta, WIDTH, 1.0 / F_PX)
    assert abs(fit.t_cross - t_c) < max(3.0 * fit.sigma_t, 1e-3)
    # a wrong gate width scales every range by the same factor: speed scales, the zero of d(t) does not
    wrong = fit_passage(t, beta, WIDTH * 1.1, 1.0 / F_PX)
    assert abs(wrong.speed / fit.speed - 1.1) < 0.01
    assert abs(wrong.t_cross - fit.t_cross) < 1e-3


def test_sigma_t_is_consistent_with_the_scatter_of_repeated_fits():
    """Over 200 noisy passages the normalised timing error has unit RMS (chi-square bounds for n = 200)."""
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 0.6, 1.0 / FPS)
    t_c = 0.66
    z = []
    for _ in range(200):
        beta = bearings_model(np.array([t_c, 90.0, 1.0, -2.0]), t, WIDTH, np.zeros_like(t))
        beta += rng.normal(0.0, 1.0 / F_PX, beta.shape)
        fit = fit_passage(t, beta, WIDTH, 1.0 / F_PX, psi=np.zeros_like(t))
        z.append((fit.t_cross - t_c) / fit.sigma_t)
    rms = np.sqrt(np.mean(np.square(z)))
    # chi2(200)/200 lies in [0.73, 1.29] with 99.8 % probability; sigma is inflated, never deflated
    assert 0.8 < rms < np.sqrt(1.29)


def test_lever_arm_camera_aft_crosses_after_the_cg():
    normal = np.array([0.0, 1.0])  # flying east
    lever_ned = np.array([0.0, -0.4, -0.5])  # 0.4 m aft, 0.5 m up, aircraft heading east
    t_cg, lat_cg = lever_arm_correction(10.0, 1.0, 80.0, lever_ned, normal)
    assert t_cg == pytest.approx(10.0 - 0.4 / 80.0)  # 5 ms at 80 m/s: the camera is not at the CG
    assert lat_cg == pytest.approx(1.0)
    # a camera 0.3 m right of the CG sees the gate 0.3 m further right than the CG passes
    _, lat = lever_arm_correction(10.0, 1.0, 80.0, np.array([-0.3, 0.0, 0.0]), normal)  # right of east = south
    assert lat == pytest.approx(0.7)


def test_too_few_frames_is_refused_not_extrapolated():
    with pytest.raises(ValueError):
        fit_passage(np.array([0.0, 0.03]), np.zeros((2, 2)), WIDTH, 1e-3)


def test_a_gate_approached_heading_south_is_timed_across_the_azimuth_wrap():
    """Absolute azimuths near +-pi (flying south) must not break the fit: residuals are angles."""
    rng = np.random.default_rng(6)
    t_c = 3.0
    t = np.arange(2.3, 2.95, 1.0 / FPS)
    beta = bearings_model(np.array([t_c, 90.0, 1.0, 0.0, np.pi - 0.02, 0.0]), t, WIDTH, None)
    beta = np.angle(np.exp(1j * (beta + rng.normal(0.0, 1.0 / F_PX, beta.shape))))  # wrapped, as measured
    assert np.ptp(beta) > np.pi  # the two pylons straddle the wrap
    fit = fit_passage(t, np.unwrap(beta, axis=0), WIDTH, 1.0 / F_PX)
    assert abs(fit.t_cross - t_c) < max(3.0 * fit.sigma_t, 1e-3)
    assert abs(fit.lateral - 1.0) < 0.2


def _degenerate_windows(rng):
    """Windows a real track can produce that hold no passage: static, receding, swapped, coincident pylons,
    a single instant, wild values, overflowing times."""
    t = np.arange(10) / FPS
    yield t, np.zeros((10, 2))  # both pylons on one ray
    yield t, np.tile([0.1, -0.1], (10, 1))  # left and right swapped
    yield t, np.tile([-0.2, 0.2], (10, 1))  # no looming: a gate at constant range
    yield t, np.stack([-0.3 + 0.01 * t, 0.3 - 0.01 * t], axis=1)  # receding
    yield np.full(10, 3.0), np.tile([-0.2, 0.2], (10, 1))  # one instant repeated
    yield t * 1e300, np.tile([-0.2, 0.2], (10, 1))
    for _ in range(40):
        yield np.sort(rng.uniform(0, 1, 8)), rng.uniform(-np.pi, np.pi, (8, 2))


@pytest.mark.parametrize("known_heading", [True, False])
def test_a_degenerate_window_is_rejected_with_a_reason_never_a_non_finite_fit(known_heading):
    rng = np.random.default_rng(11)
    reasons = set()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no NaN / overflow warning either
        for t, beta in _degenerate_windows(rng):
            psi = np.zeros_like(t) if known_heading else None
            try:
                fit = fit_passage(t, beta, WIDTH, 0.5 / F_PX, psi)
            except FitRejected as exc:
                reasons.add(exc.reason)
                continue
            assert all(np.isfinite(v) for v in dataclasses.astuple(fit))
            assert fit.speed > 0 and fit.sigma_t > 0
    assert reasons  # the static and the swapped windows cannot be fitted


def test_a_non_finite_bearing_is_rejected_as_non_finite_input():
    t = np.arange(10) / FPS
    beta = bearings_model(np.array([0.5, 90.0, 0.0, 0.0]), t, WIDTH, np.zeros_like(t))
    beta[4, 1] = np.nan
    with pytest.raises(FitRejected) as exc:
        fit_passage(t, beta, WIDTH, 0.5 / F_PX, np.zeros_like(t))
    assert exc.value.reason == "non_finite_input"


def test_misfit_test_never_judges_against_less_than_the_assumed_bearing_noise():
    from collections import Counter
    from types import SimpleNamespace

    from vision.stage import _consistent

    cands = [SimpleNamespace(fit=SimpleNamespace(rms_residual=r)) for r in (0.5e-3, 0.6e-3, 0.7e-3, 1.7e-3)]
    rejected = Counter()
    assert len(_consistent(cands, 2.0, rejected)) == 3 and rejected["misfit"] == 1  # 1.7 > 2 x median 0.65
    assert len(_consistent(cands, 2.0, Counter(), floor=1e-3)) == 4  # within 2 x the 1e-3 noise floor


def test_known_heading_refit_weighs_the_error_both_bearings_share():
    """The AHRS heading error turns both bearings of a frame alike (1 deg frame to frame, ~10 px at 1280 px):
    the refit with the heading (``fit_window`` with the gate's direction) weighs their difference, the looming,
    apart from their sum.  Over 100 off-centre passages with that noise it times them better than the plain
    fit, which took the heading as exact (on the old code ``fit_window`` was that fit: ratio 1), and its sigma
    is not too small."""
    from vision.params import TimingParams
    from vision.passages import PassageWindow, fit_window

    rng = np.random.default_rng(6)
    t = np.arange(0.0, 0.6, 1.0 / FPS)
    t_c = 0.66
    e_new, e_plain, z = [], [], []
    for _ in range(100):
        beta = bearings_model(np.array([t_c, 90.0, 5.0, 0.0]), t, WIDTH, np.zeros_like(t))
        beta = beta + rng.normal(0.0, 1.0 / F_PX, beta.shape) + rng.normal(0.0, np.radians(1.0), (len(t), 1))
        fit = fit_window(PassageWindow(t, beta, np.arange(len(t)), 0.8, len(t) - 1), WIDTH, 1.0 / F_PX, 0.0,
                         TimingParams())
        plain = fit_passage(t, beta, WIDTH, 1.0 / F_PX, psi=np.zeros_like(t))
        e_new.append(fit.t_cross - t_c)
        e_plain.append(plain.t_cross - t_c)
        z.append((fit.t_cross - t_c) / fit.sigma_t)
    rms_new, rms_plain = np.sqrt(np.mean(np.square(e_new))), np.sqrt(np.mean(np.square(e_plain)))
    assert rms_new < 0.85 * rms_plain  # measured 1.31 against 1.70 ms
    assert np.sqrt(np.mean(np.square(z))) < 1.0  # never overconfident


def test_a_common_bearing_error_of_zero_is_the_plain_fit():
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 0.6, 1.0 / FPS)
    beta = bearings_model(np.array([0.66, 90.0, 2.0, -3.0]), t, WIDTH, np.zeros_like(t))
    beta = beta + rng.normal(0.0, 1.0 / F_PX, beta.shape)
    a = fit_passage(t, beta, WIDTH, 1.0 / F_PX, psi=np.zeros_like(t), sigma_common=0.0)
    b = fit_passage(t, beta, WIDTH, 1.0 / F_PX, psi=np.zeros_like(t))
    assert a == b
    with pytest.raises(FitRejected):
        fit_passage(t, beta, WIDTH, 1.0 / F_PX, psi=np.zeros_like(t), sigma_common=np.nan)


def test_a_crossing_is_extrapolated_as_far_as_a_10_g_pull_cannot_leave_the_gate():
    """Pylons lost 0.33 s before the gate line (35 m out at 95 m/s: near pylons outlined late without telemetry):
    a 10-g pull moves the aircraft 1/2 a t^2 = 5.3 m < w / 2 = 7 m in that time, so it still passes between the
    pylons (before, 0.25 s and 30 m were the limit and the passage was lost); 0.45 s (9.9 m) is not a passage."""
    from vision.params import TimingParams
    from vision.passages import PassageWindow, is_passage, passage_horizon
    from vision.timing import PassageFit

    p = TimingParams()
    assert abs(passage_horizon(14.0, p) - np.sqrt(14.0 / (10 * 9.80665))) < 1e-12
    times = np.arange(20) / 30.0
    w = PassageWindow(times, np.zeros((20, 2)), np.arange(20), 0.9, 19)
    for dt, expected in ((0.33, True), (0.45, False)):
        fit = PassageFit(times[-1] + dt, 0.005, 95.0, 0.5, 0.3, 0.0, 1e-3, 20, 95.0 * dt)
        assert bool(is_passage(fit, w, 14.0, 30.0, p)) is expected

