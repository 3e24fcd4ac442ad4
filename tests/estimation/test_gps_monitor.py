"""The sequential GPS consistency test (estimation/gps_monitor.py) and the robust filters with it.

End-to-end cases run the real-flight-like log of tests/support/fault_flight.py (the paper's Q2,
so the filter's velocity can follow a drag-off) with one fault each; the same run with the test
off (the code before it) is the contrast.
"""

import numpy as np
import pytest

from estimation import fastukf
from estimation.filters import run_filter
from estimation.gating import gate_threshold
from estimation.gps_monitor import ConsistencyWindow
from estimation.smoother import smooth
from tests.support import fault_flight as ff

R = 2.5**2 * np.eye(2)  # GPS
P = 2.0**2 * np.eye(2)  # position prediction of the aided filter


def _feed(win, nus, S=P + R, dt=0.2):
    return np.array([win.accept(k * dt, nu, S, True) for k, nu in enumerate(nus)])


def test_a_consistent_filter_almost_never_alarms():
    rng = np.random.default_rng(0)
    L = np.linalg.cholesky(P + R)
    win = ConsistencyWindow(1.0, 5.0)
    ok = _feed(win, rng.normal(size=(20000, 2)) @ L.T)  # 20 000 fixes at 5 Hz: 1.1 h
    assert win.threshold == pytest.approx(gate_threshold(5.0, 2))
    assert (~ok).sum() <= 2  # stated: <= 0.01 false alarms per hour by the union bound


def test_a_bias_under_the_gate_on_every_fix_is_caught_within_the_window():
    rng = np.random.default_rng(1)
    L = np.linalg.cholesky(P + R)
    nus = rng.normal(size=(40, 2)) @ L.T
    nus[20:] += [9.0, 0.0]  # d^2 ~ 8 per fix
    d2 = np.einsum("ki,ij,kj->k", nus, np.linalg.inv(P + R), nus)
    assert np.all(d2 < gate_threshold(5.0, 2))  # every fix passes the 5-sigma gate (28.7)
    win = ConsistencyWindow(1.0, 5.0)
    ok = _feed(win, nus)
    assert ok[:20].all()
    first = int(np.argmin(ok[20:]))
    assert not ok[20 + first] and first <= 5  # within 1 s (5 fixes)
    assert not ok[20 + first:].any()  # the alarm holds while the bias is there


def test_the_alarm_ends_when_the_window_has_forgotten_the_bias_or_the_gate_rejected_a_fix():
    S = P + R
    for clear_by_gate in (False, True):
        win = ConsistencyWindow(1.0, 5.0)
        t = 0.0
        for _ in range(6):
            assert win.accept(t, np.zeros(2), S, True)
            t += 0.2
        biased = [win.accept(t + 0.2 * k, np.array([12.0, 0.0]), S, True) for k in range(4)]
        assert not biased[-1]  # alarm
        t += 0.8
        if clear_by_gate:
            assert not win.accept(t, np.array([2000.0, 0.0]), S, False)  # gated: empties the window
            assert win.accept(t + 0.2, np.zeros(2), S, True)
        else:
            back = [win.accept(t + 0.2 * k, np.zeros(2), S, True) for k in range(7)]
            assert not back[0] and back[-1]  # held for under one window, then accepted


def test_a_held_offset_of_3_sigma_of_the_dead_reckoned_prediction_stays_rejected():
    """The stated conservative choice: rejected fixes count as independent, so a held offset is
    re-accepted only when its mean is within ~2.2 per-fix sigma, not at the 5-sigma gate, and only
    over half a window at least (re-acquisition after dead reckoning)."""
    S = 30.0**2 * np.eye(2) + R  # a prediction that has dead-reckoned for seconds
    win = ConsistencyWindow(1.0, 5.0)
    win.enforced = True
    offset = np.array([3.0 * np.sqrt(S[0, 0]), 0.0])  # d^2 = 9 per fix: inside the gate
    ok = [win.accept(0.2 * k, offset, S, True) for k in range(20)]
    # re-acquisition after dead reckoning: not the first fixes of the fresh window, judged alone at the
    # gate (the code before took the first two, and the filter was pulled onto a held jam)
    assert not any(ok)
    ok = [win.accept(4.0 + 0.2 * k, 0.5 * offset, S, True) for k in range(12)]  # back to 1.5 sigma
    assert ok[-1]


# ---- end to end: the real-flight-like log ---------------------------------------------------------


@pytest.fixture(scope="module")
def flight():
    return ff.flight_and_setup()


def _run(flight, fault, variant, window=True, **kw):
    f, (x0, P0, Q1, Q2) = flight
    res = run_filter(f.t_u, f.u, ff.streams_with_fault(f, fault), x0, P0, Q1, Q2, variant=variant,
                     config=ff.robust_config(window, **kw))
    return res, ff.horizontal_error(f, res)


RAMP = {"kind": "ramp", "start": 5.0, "end": 10.0, "magnitude": 100.0, "ramp": 3.0}


@pytest.mark.parametrize("variant", ["imm", "ukf"])
def test_a_drag_off_ramp_is_caught_and_the_filter_returns_to_gps_after_it(flight, variant):
    res, err = _run(flight, RAMP, variant)
    old, err_old = _run(flight, RAMP, variant, window=False)
    inside = (res.time >= RAMP["start"]) & (res.time <= RAMP["end"])
    after = res.time >= RAMP["end"] + 4.0
    # caught ~1 s into the ramp (33 m/s): the filter had followed ~1/3 of it, not all (this flight has the
    # paper's Q2); 34 m off when it ends, it re-acquires once a half window's mean is consistent with its grown
    # dead-reckoned covariance: 3.6-3.8 s measured (the first fix alone, at the gate, took 2 s; issue 13's bar: 5 s)
    assert err[inside].max() < 40.0, f"{variant}: {err[inside].max():.1f} m inside the ramp"
    assert err[after].max() < 5.0, f"{variant}: {err[after].max():.1f} m 4 s after it (no lock-out)"
    assert err_old[inside].max() > 90.0 and err_old[after].max() > 50.0  # before: followed, then locked out
    if variant == "imm":
        f = flight[0]
        caught = ff.flagged_fraction(f, res, RAMP["start"], RAMP["end"])[0]
        # flagged after the ramp only until re-acquisition (19 fixes measured, before end + 4 s), not after it
        assert caught > 0.7 and ff.flagged_fraction(f, res, RAMP["start"], RAMP["end"] + 4.0)[1] <= 3
        assert ff.flagged_fraction(f, old, RAMP["start"], RAMP["end"])[0] < 0.1  # before: never flagged


@pytest.mark.parametrize("fault, inside_max, after_max", [
    ({"kind": "frozen", "start": 5.0, "end": 8.0}, 15.0, 5.0),
    ({"kind": "late", "start": 5.0, "end": 8.0, "delay": 0.5}, 10.0, 5.0),
], ids=["frozen", "late"])
def test_the_imm_flags_a_frozen_or_late_gps_and_recovers(flight, fault, inside_max, after_max):
    res, err = _run(flight, fault, "imm")
    old, err_old = _run(flight, fault, "imm", window=False)
    inside = (res.time >= fault["start"]) & (res.time <= fault["end"])
    after = res.time >= fault["end"] + 2.0
    assert err[inside].max() < inside_max and err[after].max() < after_max
    assert ff.flagged_fraction(flight[0], res, fault["start"], fault["end"])[0] > 0.9
    assert err_old[inside].max() > 30.0  # before: the IMM followed the stale / late fixes


def test_the_sequential_test_is_off_in_the_paper_profile_and_on_in_the_robust_one():
    from pipeline.io.sensor_specs import SensorSpecs
    from pipeline.stages.estimate import profile_config

    assert "gps_window" not in profile_config("paper", SensorSpecs())
    assert profile_config("robust", SensorSpecs())["gps_window"] == SensorSpecs().gps_consistency_window == 1.0
    assert profile_config("robust", SensorSpecs(gps_consistency_window=0.0))["gps_window"] is None


@pytest.mark.skipif(not fastukf.available(), reason="numba not installed")
@pytest.mark.parametrize("variant", ["ukf", "aukf", "imm"])
@pytest.mark.parametrize("backward", [False, True])
def test_numba_and_numpy_take_the_same_sequential_decisions(flight, variant, backward):
    f, (x0, P0, Q1, Q2) = flight
    start = f.truth[-1] if backward else x0
    streams = ff.streams_with_fault(f, RAMP)
    runs = [run_filter(f.t_u, f.u, streams, start, P0, Q1, Q2, variant=variant, backward=backward,
                       config=ff.robust_config(backend=b)) for b in ("numpy", "numba")]
    a, b = (r.innovations["gps"].accepted for r in runs)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(runs[0].x, runs[1].x, atol=1e-9, rtol=0)
    if variant == "imm":
        np.testing.assert_allclose(runs[0].model_prob, runs[1].model_prob, atol=1e-9)
    else:
        assert (~a).sum() >= 5  # the ramp's fixes were rejected (gate or sequential test), both backends


def test_the_smoother_runs_the_test_backward_too(flight):
    f, (x0, P0, Q1, Q2) = flight
    streams = ff.streams_with_fault(f, RAMP)
    res = smooth("ukf", f.t_u, f.u, streams, x0, P0, Q1, Q2, config=ff.robust_config())
    old = smooth("ukf", f.t_u, f.u, streams, x0, P0, Q1, Q2, config=ff.robust_config(False))
    err, err_old = ff.horizontal_error(f, res), ff.horizontal_error(f, old)
    inside = (res.time >= RAMP["start"]) & (res.time <= RAMP["end"])
    assert res.backward.innovations["gps"].n_rejected > old.backward.innovations["gps"].n_rejected
    assert err[inside].max() < 0.5 * err_old[inside].max()


def test_a_held_step_is_not_followed_and_gps_is_back_within_2s_after_it(flight):
    """Regression guard (today's code passes it too on this flight): no lock-out after a step."""
    fault = {"kind": "step", "start": 5.0, "end": 10.0, "magnitude": 150.0}
    res, err = _run(flight, fault, "imm")
    inside = (res.time >= fault["start"]) & (res.time <= fault["end"])
    after = res.time >= fault["end"] + 2.0
    assert err[inside].max() < 15.0  # dead reckoning, not the 150 m offset
    assert err[after].max() < 5.0
    caught, false = ff.flagged_fraction(flight[0], res, fault["start"], fault["end"])
    assert caught > 0.9 and false <= 3
