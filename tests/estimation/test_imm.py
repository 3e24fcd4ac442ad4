"""Guards of the IMM (estimation/imm.py and run_imm): mixing maths, quaternion handling, detection of
a jammed GPS window on a synthetic flight."""

import numpy as np
import pytest

from estimation import fastukf, imm, model
from estimation import measurements as ms
from estimation.filters import FilterConfig, run_imm, run_ukf
from estimation.linalg import gaussian_log_likelihood
from tests.support.est_flight import SIG_GPS, filter_setup, make_flight

JAM = (8.0, 14.0)  # s; inside it the GPS noise is 10x (variance x100, model 2's assumption)


@pytest.fixture(scope="module")
def jam_case():
    f = make_flight(20.0, seed=5)
    rng = np.random.default_rng(6)
    jammed = (f.t_gps >= JAM[0]) & (f.t_gps < JAM[1])
    gps = f.gps + jammed[:, None] * rng.normal(0.0, 10 * SIG_GPS, f.gps.shape)
    streams = f.streams(gps=False) + [ms.gps_stream(f.t_gps, gps, SIG_GPS)]
    x0, P0, Q1, Q2 = filter_setup(f, seed=7)
    return f, run_imm(f.t_u, f.u, streams, x0, P0, Q1, Q2)


def test_model_2_probability_rises_within_2s_of_jamming_and_falls_within_5s_after(jam_case):
    f, res = jam_case
    p2 = res.model_prob[:, 1]
    t = res.time
    assert np.any(p2[(t >= JAM[0]) & (t <= JAM[0] + 2.0)] > 0.5)
    assert np.any(p2[(t >= JAM[1]) & (t <= JAM[1] + 5.0)] < 0.5)
    before = (t > 2.0) & (t < JAM[0])
    assert np.mean(p2[before] < 0.5) > 0.9  # good GPS: model 1 most of the time


def test_model_probabilities_change_only_at_gps_epochs_and_sum_to_one(jam_case):
    f, res = jam_case
    np.testing.assert_allclose(res.model_prob.sum(axis=1), 1.0)
    changes = np.nonzero(np.any(np.diff(res.model_prob, axis=0) != 0, axis=1))[0] + 1
    gps_rows = set(res.innovations["gps"].row.tolist())
    assert set(changes.tolist()) <= gps_rows
    np.testing.assert_allclose(res.model_prob[0], [0.5, 0.5])


def test_imm_position_stays_consistent_through_the_jammed_window(jam_case):
    f, res = jam_case
    _, x, P = res.at_inputs()
    err = x[:, 7:9] - f.truth[:, 7:9]
    d2 = np.einsum("ni,nij,nj->n", err, np.linalg.inv(P[:, 7:9, 7:9]), err)
    from scipy.stats import chi2

    assert np.mean(d2[50:] < chi2.ppf(0.999, 2)) > 0.95


def test_imm_with_identical_models_equals_the_ukf():
    f = make_flight(3.0, seed=8)
    x0, P0, Q1, Q2 = filter_setup(f)
    cfg = FilterConfig(imm_gps_scale=1.0)
    a = run_imm(f.t_u, f.u, f.streams(), x0, P0, Q1, Q2, config=cfg)
    b = run_ukf(f.t_u, f.u, f.streams(), x0, P0, Q1, Q2, config=cfg)
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    np.testing.assert_allclose(a.P, b.P, atol=1e-9)
    np.testing.assert_allclose(a.model_prob, 0.5)


def test_mixing_is_sign_invariant_and_renormalises_quaternions():
    rng = np.random.default_rng(9)
    x = np.zeros((2, 16))
    x[:, model.QUAT] = [[0.9, 0.1, 0.3, 0.2], [0.85, 0.2, 0.35, 0.1]]
    x[:, model.QUAT] /= np.linalg.norm(x[:, model.QUAT], axis=1, keepdims=True)
    x[:, 7:10] = rng.normal(size=(2, 3))
    A = rng.normal(size=(2, 16, 16))
    P = A @ np.swapaxes(A, 1, 2) * 1e-3
    flipped = x.copy()
    flipped[1, model.QUAT] *= -1.0
    S = np.ones(16)
    S[model.QUAT] = -1.0
    P_flipped = P.copy()  # the same estimate of model 2 written with -q: its quaternion rows and columns flip
    P_flipped[1] = S[:, None] * P[1] * S[None, :]
    mu = np.array([0.7, 0.3])
    for xs, Ps in ((x, P), (flipped, P_flipped)):
        xc, Pc = imm.imm_combine(xs, Ps, mu)
        assert np.isclose(np.linalg.norm(xc[model.QUAT]), 1.0)
    # before, the flip left P's quaternion-position cross-covariances of model 2 with the wrong sign
    np.testing.assert_allclose(imm.imm_combine(flipped, P_flipped, mu)[0], imm.imm_combine(x, P, mu)[0], atol=1e-15)
    np.testing.assert_allclose(imm.imm_combine(flipped, P_flipped, mu)[1], imm.imm_combine(x, P, mu)[1], atol=1e-15)
    if fastukf.available():  # the compiled combination flips the same way
        for a in (0, 1):
            w = mu[::-1] if a else mu
            xk, Pk = fastukf.FastUKF.combine(flipped[0], flipped[1], P_flipped[0], P_flipped[1], w)
            xr, Pr = imm.imm_combine(flipped, P_flipped, w)
            np.testing.assert_allclose(xk, xr, atol=1e-14)
            np.testing.assert_allclose(Pk, Pr, atol=1e-14)
    x0, P0, c = imm.imm_mix(flipped, P_flipped, mu, imm.PAPER_TRANSITION)
    np.testing.assert_allclose(c, imm.PAPER_TRANSITION.T @ mu)
    # mixing then combining with c is the combination with mu (law of total covariance)
    xc_mix, Pc_mix = imm.imm_combine(x0, P0, c)
    xc, Pc = imm.imm_combine(x, P, mu)
    np.testing.assert_allclose(xc_mix[7:10], xc[7:10], atol=1e-12)
    np.testing.assert_allclose(Pc_mix[7:10, 7:10], Pc[7:10, 7:10], atol=1e-12)


def test_probability_update_is_bayes_rule():
    c = np.array([0.6, 0.4])
    nu = np.array([3.0, -1.0])
    S1, S2 = np.eye(2) * 4.0, np.eye(2) * 400.0
    ll = np.array([gaussian_log_likelihood(nu, S1), gaussian_log_likelihood(nu, S2)])
    from scipy.stats import multivariate_normal

    rho = np.array([multivariate_normal(np.zeros(2), S).pdf(nu) for S in (S1, S2)])
    np.testing.assert_allclose(imm.imm_update_probabilities(c, ll), rho * c / np.sum(rho * c))


def test_backward_imm_detects_the_jammed_window_too(jam_case):
    f, fwd = jam_case
    rng = np.random.default_rng(6)
    jammed = (f.t_gps >= JAM[0]) & (f.t_gps < JAM[1])
    gps = f.gps + jammed[:, None] * rng.normal(0.0, 10 * SIG_GPS, f.gps.shape)
    streams = f.streams(gps=False) + [ms.gps_stream(f.t_gps, gps, SIG_GPS)]
    _, P0, Q1, Q2 = filter_setup(f, seed=7)
    back = run_imm(f.t_u, f.u, streams, f.truth[-1], P0, Q1, Q2, backward=True)
    p2 = back.model_prob[:, 1]
    t = back.time
    # running backward the window is entered at its end and left at its start
    assert np.any(p2[(t <= JAM[1]) & (t >= JAM[1] - 2.0)] > 0.5)
    assert np.any(p2[(t <= JAM[0]) & (t >= JAM[0] - 5.0)] < 0.5)
    np.testing.assert_allclose(back.time, fwd.time)
