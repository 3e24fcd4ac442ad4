"""GPS offset states in the IMM's model 2 (estimation.gps_offset; issue 13, item 2).

Maths: model 2's GPS prediction is the unscented transform of h = p + b; the offset propagates as a
first-order Gauss-Markov process either way in time; both backends agree.  Behaviour, on the robust
profile's 18-state filter over a short real-flight-like log without camera fixes: a 100 m offset is
absorbed by the offset states (the path stays within a few metres, inside its ellipses, and is back
under 3 m within 5 s of the end); a flight that ends inside it is smoothed no worse than filtered.
"""

import numpy as np
import pytest

from estimation import fastukf, gps_offset, model, ukf
from estimation.filters import run_filter
from estimation.gps_offset import GpsOffset
from estimation.smoother import _trailing_jam, smooth
from tests.support import offset_flight as of


def _random_state(rng):
    x = np.zeros(model.N_STATE_OFFSET)
    x[:3] = [70.0, 2.0, -1.0]
    x[model.QUAT] = model.euler_to_quaternion(0.3, 0.1, 1.2)
    x[model.POS] = [100.0, -50.0, -30.0]
    x[model.WIND] = [3.0, -4.0]
    x[model.OFFSET] = [80.0, -40.0]
    A = rng.normal(size=(20, 20))
    P = 0.5 * A @ A.T / 20 + np.diag(np.r_[np.full(3, 1.0), np.full(4, 1e-4), np.full(3, 25.0), np.full(6, 1e-4),
                                           np.full(2, 4.0), np.full(2, 900.0)])
    return x, 0.5 * (P + P.T)


def test_model_2_gps_prediction_is_the_unscented_transform_of_p_plus_b():
    x, P = _random_state(np.random.default_rng(1))
    gps = slice(1, 3)
    y1, Pyy1, Pxy1 = ukf.predict_measurements(x, P, [model.h_tas, model.h_gps], ukf.CUBATURE)
    got = gps_offset.add_offset(x, P, y1, Pyy1, Pxy1, gps)
    want = ukf.predict_measurements(x, P, [model.h_tas, lambda z: z[..., 7:9] + z[..., 18:20]], ukf.CUBATURE)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-10, atol=1e-8)
    assert abs(got[0][1] - y1[1] - 80.0) < 1e-9  # the offset shifts the predicted fix


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_offset_propagates_as_a_first_order_gauss_markov_process_either_way_in_time(direction):
    off = GpsOffset(sigma=250.0, tau=200.0)
    x, P = _random_state(np.random.default_rng(2))
    x0, P0 = x.copy(), P.copy()
    for _ in range(500):  # 100 s in 0.2 s steps
        x, P = gps_offset.propagate(x, P, direction * 0.2, off)
    a = np.exp(-100.0 / off.tau)
    np.testing.assert_allclose(x[model.OFFSET], a * x0[model.OFFSET], rtol=1e-12)
    np.testing.assert_allclose(P[model.OFFSET, model.OFFSET],
                               a**2 * P0[model.OFFSET, model.OFFSET] + off.variance * (1 - a**2) * np.eye(2),
                               rtol=1e-10)
    np.testing.assert_allclose(P[:18, model.OFFSET], a * P0[:18, model.OFFSET], rtol=1e-10)
    np.testing.assert_array_equal(P[:18, :18], P0[:18, :18])  # the other states are not touched


def test_the_backward_run_holds_the_forward_mode_over_a_trailing_jam_only():
    t = np.arange(0.0, 20.0, 0.2)
    mu2 = np.where((t >= 6.0) & (t < 10.0), 1.0, 0.0)
    prob = np.column_stack([1 - mu2, mu2])
    assert _trailing_jam(t, prob, 1.0) is None  # the flight ends in good GPS: the backward IMM runs freely
    mu2 = np.where(t >= 14.0, 0.9, 0.0)
    mu2[(t > 17.0) & (t < 17.5)] = 0.2  # a dip shorter than the window inside the final jam
    prob = np.column_stack([1 - mu2, mu2])
    t_from, _, held = _trailing_jam(t, prob, 1.0)
    assert t_from == pytest.approx(14.0) and held is not None


@pytest.mark.skipif(not fastukf.available(), reason="numba is not installed")
def test_numba_backend_equals_numpy_backend_with_offset_states():
    f, (x0, P0, Q1, Q2) = of.flight(6.0)
    streams = of.streams(f, {"kind": "step", "start": 2.0, "end": 4.5, "magnitude": 100.0})
    a, b = (run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, variant="imm", config=of.config(Q2, backend=be))
            for be in ("numpy", "numba"))
    assert a.model_prob[f.t_u.searchsorted(4.0), 1] > 0.5  # model 2 and its offset states did run
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(a.model_prob, b.model_prob, atol=1e-9)


@pytest.fixture(scope="module")
def step_runs():
    f, (x0, P0, Q1, Q2) = of.flight(20.0)
    streams = of.streams(f, {"kind": "step", "start": 6.0, "end": 14.0, "magnitude": 100.0})
    return f, {o: run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, variant="imm", config=of.config(Q2, offset=o))
               for o in (True, False)}


def test_a_100m_gps_offset_without_camera_fixes_is_absorbed_by_the_offset_states_and_recovered_within_5s(step_runs):
    f, runs = step_runs
    res = runs[True]
    err, inside = of.errors(f, res.time, res.x, res.P[:, model.POS, model.POS])
    old, _ = of.errors(f, runs[False].time, runs[False].x, runs[False].P[:, model.POS, model.POS])
    fault = (res.time >= 6.0) & (res.time <= 14.0)
    # the path is the dead reckoning (16 m after 8 s, measured), not pulled by the 100 m offset; with the robust
    # profile's physical Q2 (estimate.robust_Q2) the white 250 m model is no longer pulled either (9.8 m RMSE
    # against 9.2 m); with the paper's Q2 it was (> 2x), the offset states' first gain, now the Q2's
    # (with the rollback at the switch, estimation/gps_rollback.py, both runs improved, 7.8 -> 5.6 m and 8.2 -> 5.5 m
    # measured: within 2 % of each other, the offset states no longer the better by a margin)
    assert err[fault].max() < 25.0 and np.sqrt(np.mean(err[fault] ** 2)) <= 1.05 * np.sqrt(np.mean(old[fault] ** 2))
    assert inside.mean() >= 0.97 and inside[fault].mean() >= 0.97
    assert err[res.time >= 19.0].max() < 3.0  # back under 3 m within 5 s of the end
    assert res.model_prob[fault & (res.time > 7.0), 1].mean() > 0.95


def test_a_flight_ending_inside_a_gps_offset_is_smoothed_no_worse_than_filtered():
    f, (x0, P0, Q1, Q2) = of.flight(20.0)
    streams = of.streams(f, {"kind": "step", "start": 15.0, "end": 21.0, "magnitude": 100.0})
    res = smooth("imm", f.t_u, f.u, streams, x0, P0, Q1, Q2, config=of.config(Q2))
    err_f, in_f = of.errors(f, res.time, res.forward.x, res.forward.P_pos)
    err_s, in_s = of.errors(f, res.time, res.x, res.P[:, model.POS, model.POS])
    jam = res.time >= 15.0
    assert np.sqrt(np.mean(err_s**2)) <= np.sqrt(np.mean(err_f**2))
    assert np.sqrt(np.mean(err_s[jam] ** 2)) < 5.0 and np.sqrt(np.mean(err_f[jam] ** 2)) < 5.0
    assert in_s.mean() >= 0.97 and in_f.mean() >= 0.97


def test_a_flight_ending_in_a_long_jam_is_smoothed_no_worse_than_filtered():
    """37 s of a silent 40 m jam to the end: the forward's dead-reckoned covariance grows until model 1
    takes the jammed GPS back, and a backward run started from that end state follows the jam.  Over the
    trailing jam the backward run is not independent of the forward (it holds the forward's model
    probabilities), so the smoothed estimate there is the forward one (before: smoother 81 m, filter 52 m)."""
    f, (x0, P0, Q1, Q2) = of.flight(45.0)
    streams = of.streams(f, {"kind": "jam", "start": 8.0, "end": 46.0, "magnitude": 40.0})
    res = smooth("imm", f.t_u, f.u, streams, x0, P0, Q1, Q2, config=of.config(Q2))
    err_f, in_f = of.errors(f, res.time, res.forward.x, res.forward.P_pos)
    err_s, in_s = of.errors(f, res.time, res.x, res.P[:, model.POS, model.POS])
    held = res.time >= _trailing_jam(res.time, res.forward.model_prob, of.SPECS.gps_consistency_window)[0]
    assert held[-1] and held.mean() > 0.7  # the forward flagged the jam: the case is what it says
    np.testing.assert_array_equal(res.x[held], res.forward.x[held])
    assert not res.fusion_keep[held].any()
    # the rows before it are fused (their RMSE moves by 0.08 m); 1 cm of tolerance on 52 m
    assert np.sqrt(np.mean(err_s**2)) <= np.sqrt(np.mean(err_f**2)) + 0.01
    assert in_s[held].mean() >= in_f[held].mean()


@pytest.mark.parametrize("variant", ["ukf", "aukf"])
def test_a_single_model_smoother_is_no_worse_than_its_filter_over_a_trailing_jam(variant):
    """The UKF / AUKF-CS smoothers on the same flight: the forward's gate refuses the jammed GPS to the end.
    A backward filter started there from its diffuse prior would take the jammed GPS (its only absolute
    reference) and carry its pull into the rows before; so the backward pass goes without the GPS the forward
    refused to the end and every row is fused.  Measured: UKF smoother 85.8 m against its filter's 90.5 m,
    AUKF-CS 42.6 against 45.4 m; before the trailing stretch 0.74 / 0.71 m against 1.59 / 1.60 m.  Before
    (the trailing rows the forward's, the rows before fused with a backward run that had followed the jam):
    the smoother equalled the filter over the stretch, and on the demo race Smoother 1 + G was 1.53 m
    against its filter's 1.26 m (now 0.84 m)."""
    from estimation.smoother import _trailing_rejection

    f, (x0, P0, Q1, Q2) = of.flight(45.0)
    streams = of.streams(f, {"kind": "jam", "start": 8.0, "end": 46.0, "magnitude": 40.0})
    res = smooth(variant, f.t_u, f.u, streams, x0, P0, Q1, Q2, config=of.config(Q2))
    err_f, _ = of.errors(f, res.time, res.forward.x, res.forward.P_pos)
    err_s, _ = of.errors(f, res.time, res.x, res.P[:, model.POS, model.POS])
    start = _trailing_rejection(res.forward.innovations, res.time, of.SPECS.gps_consistency_window)
    assert start is not None and res.time[start] < 20.0  # the forward refused the jam: the case is what it says
    assert not np.any(res.backward.innovations["gps"].time >= res.time[start])  # the backward went without them
    assert res.fusion_keep[start:].all(axis=1).mean() > 0.9  # the trailing rows are fused
    rms = lambda e: np.sqrt(np.mean(e**2))  # noqa: E731
    assert rms(err_s) < rms(err_f) and rms(err_s[start:]) < rms(err_f[start:])
    assert rms(err_s[:start]) < 0.75 * rms(err_f[:start])  # the good stretch before is smoothed again
