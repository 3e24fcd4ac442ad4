"""The rollback at the sequential GPS test's alarm (estimation/gps_rollback.py) and the IMM around it.

Unit cases on a linear constant-velocity step (where the undo is exact); end to end the robust
profile's filter on the 21 s synthetic flight of tests/support/offset_flight.py (no camera fixes) with
drag-off ramps of 100 m over 3 s (33 m/s, the bench's) and slower / faster ones.
"""

import numpy as np
import pytest

from estimation import model
from estimation.filters import run_filter
from estimation.gps_rollback import Rollback, undo
from pipeline.sim.faults import _direction
from tests.support import fault_flight as ff
from tests.support import offset_flight as of

GPS = slice(0, 2)


def _state(n=18):
    x = np.zeros(n)
    x[model.QUAT] = [1.0, 0.0, 0.0, 0.0]  # level, north: body = NED
    x[0] = 80.0
    rng = np.random.default_rng(3)
    A = rng.normal(size=(n, n))
    P = A @ A.T / n + np.eye(n)
    P[model.QUAT, :] = P[:, model.QUAT] = 0.0  # the attitude known: a fix leaves the quaternion, body = NED
    return x, P


def _gps_update(x, P, nu):
    """A linear horizontal-position fix of sigma 2.5 m: (x+, P+, P_xy, S)."""
    P_xy = P[:, 7:9]
    S = P[7:9, 7:9] + 6.25 * np.eye(2)
    K = np.linalg.solve(S, P_xy.T).T
    return x + K @ nu, P - K @ S @ K.T, P_xy, S


def _propagate(x, P, dt):
    """Constant NED velocity over dt (level, north: u, v, w are the NED velocity)."""
    F = np.eye(x.shape[0])
    F[7:10, 0:3] = dt * np.eye(3)
    return F @ x, F @ P @ F.T


def test_the_undo_takes_back_a_fix_and_what_its_velocity_correction_did_since_exactly():
    x0, P0 = _state()
    nu = np.array([7.0, -3.0])
    x1, P1, P_xy, S = _gps_update(x0, P0, nu)
    rb = Rollback(1.0)
    rb.record(0.0, x0, P_xy, S, nu, GPS)
    # 0.6 s later: the fix's velocity correction has moved the position; the undo takes both back
    xa, Pa = _propagate(x1, P1, 0.6)
    xb, Pb = _propagate(x0, P0, 0.6)
    d, F = rb.take(0.6)
    xu, Pu = undo(xa, Pa, d, F)
    pv = np.r_[0:3, 7:10]
    np.testing.assert_allclose(xu[pv], xb[pv], atol=1e-9)
    # the covariance of position and velocity is the one without the fix (the doubt given back)
    np.testing.assert_allclose(Pu[np.ix_(pv, pv)], Pb[np.ix_(pv, pv)], rtol=1e-9, atol=1e-9)
    assert rb.take(0.8) is None  # taken once


def test_the_undo_along_a_direction_leaves_exactly_the_update_by_the_fixs_component_across_it():
    """The rollback at the IMM's switch undoes only the part along the refused fix's innovation u: in the
    linear limit the result is the filter that assimilated only a^T y of the fix (a perpendicular to u,
    the component a fault along u cannot bias), to rounding."""
    x0, P0 = _state()
    nu = np.array([7.0, -3.0])
    x1, P1, P_xy, S = _gps_update(x0, P0, nu)
    rb = Rollback(1.0)
    rb.record(0.0, x0, P_xy, S, nu, GPS)
    u = np.array([np.cos(0.7), np.sin(0.7)])
    a = np.array([-u[1], u[0]])
    # the scalar fix a^T y: h = a^T H, its variance a^T S a
    Pa = P_xy @ a
    Ka = Pa / (a @ S @ a)
    xs, Ps = x0 + Ka * (a @ nu), P0 - np.outer(Ka, Pa)
    xa, Pa_ = _propagate(x1, P1, 0.6)
    xb, Pb = _propagate(xs, Ps, 0.6)
    xu, Pu = undo(xa, Pa_, *rb.take(0.6, along=u))
    pv = np.r_[0:3, 7:10]
    np.testing.assert_allclose(xu[pv], xb[pv], atol=1e-9)
    np.testing.assert_allclose(Pu[np.ix_(pv, pv)], Pb[np.ix_(pv, pv)], rtol=1e-9, atol=1e-9)
    assert np.linalg.norm(xu[7:9] - xa[7:9]) > 0.1  # something was undone


@pytest.mark.parametrize("n", [model.N_STATE_OFFSET, model.N_STATE_VERR + 2])  # model 2 without / with dv states
def test_fixes_older_than_the_window_are_kept_and_model_2_keeps_p_plus_b(n):
    x0, P0 = _state(n)
    rb = Rollback(1.0)
    _, _, P_xy, S = _gps_update(x0, P0, np.zeros(2))
    rb.record(0.0, x0, P_xy, S, np.array([5.0, 0.0]), GPS)
    rb.record(1.4, x0, P_xy, S, np.array([5.0, 0.0]), GPS)
    d, F = rb.take(1.6)  # the fix at 0.0 is 1.6 s old: outside the 1 s window
    d1 = Rollback(1.0)
    d1.record(1.4, x0, P_xy, S, np.array([5.0, 0.0]), GPS)
    np.testing.assert_allclose(d, d1.take(1.6)[0])
    xu, Pu = undo(x0, P0, d, F)
    np.testing.assert_allclose(xu[7:9] + xu[model.OFFSET], x0[7:9] + x0[model.OFFSET], atol=1e-12)
    assert np.all(np.linalg.eigvalsh(Pu - P0) >= -1e-9)


def test_a_weighed_fix_is_undone_by_its_share():
    x0, P0 = _state()
    _, _, P_xy, S = _gps_update(x0, P0, np.zeros(2))
    full, half = Rollback(1.0), Rollback(1.0)
    for rb in (full, half):
        rb.record(0.0, x0, P_xy, S, np.array([4.0, 2.0]), GPS)
    half.weigh_last(0.0, 0.5)
    np.testing.assert_allclose(half.take(0.2)[0], 0.5 * full.take(0.2)[0])


# ---- end to end ----------------------------------------------------------------------------------


def _ramp(magnitude, duration=3.0):
    return {"kind": "ramp", "start": 6.0, "end": 14.0, "magnitude": magnitude, "ramp": duration}


@pytest.fixture(scope="module")
def runs():
    f, (x0, P0, Q1, Q2) = of.flight(21.0)
    out = {}
    for mag in (100.0, 60.0):
        res = run_filter(f.t_u, f.u, of.streams(f, _ramp(mag)), x0, P0, Q1, Q2, variant="imm", config=of.config(Q2))
        out[mag] = res
    return f, out


def test_what_a_drag_off_pulled_in_before_the_alarm_is_undone(runs):
    f, out = runs
    res = out[100.0]
    err, inside = of.errors(f, res.time, res.x, res.P[:, model.POS, model.POS])
    alarm = res.time[np.argmax(res.model_prob[:, 1] > 0.5)]
    assert 6.0 < alarm < 7.0  # caught within the test's 1 s window
    # the switch came on a fix model 1's gate refused: the rollback follows the next fix's confirmation
    after = (res.time >= alarm + 0.2) & (res.time <= alarm + 1.0)
    # measured 1.8-2.7 m (the code before: 5.5-6.1 m, the ~4 m the window's fixes had pulled in, and the
    # velocity they had pulled, integrated)
    assert err[after].max() < 3.0, f"{err[after].max():.1f} m in the 1 s after the alarm"
    assert inside[res.time >= alarm].all()  # the ellipse holds from the alarm on


def test_a_drag_off_is_flagged_with_f1_095_and_the_good_gps_after_it_is_not_flagged(runs):
    f, out = runs
    res = out[100.0]
    caught, false = ff.flagged_fraction(f, res, 6.0, 14.0)
    n_bad = int(((f.t_gps >= 6.0) & (f.t_gps <= 14.0)).sum())
    hit = caught * n_bad
    f1 = 2.0 * hit / (hit + false + n_bad)
    # measured 0.925 / 0 / 0.961; the code before 0.925 / 4 / 0.914: the good fixes after the end counted
    # against model 1 at the gate while it re-acquired (now at the window's own statistic)
    assert false <= 1 and f1 >= 0.95, (caught, false, f1)
    g = res.innovations["gps"]
    back = g.time[(g.time > 14.0)]
    err = ff.horizontal_error(f, res)
    assert err[res.time >= 14.0 + 1.0].max() < 3.0  # the good GPS taken back within 1 s (bar: 5 s)
    assert back.size > 0


def test_a_slower_drag_off_is_not_taken_back_after_the_rollback(runs):
    """Guard (the code before passes it too): a 20 m/s ramp under the rolled-back, wider ellipse.  A first
    version rolled back whenever the IMM switched, without putting model 1 into re-acquisition: its test,
    now against the wider covariance, took the ramp back and locked onto it (64 m inside, 111 m after)."""
    f, out = runs
    res = out[60.0]
    err, inside = of.errors(f, res.time, res.x, res.P[:, model.POS, model.POS])
    ramp = (res.time >= 6.0) & (res.time <= 14.0)
    assert err[ramp].max() < 15.0 and err[res.time >= 19.0].max() < 3.0
    assert inside.mean() >= 0.97


def test_a_300m_outlier_that_moves_the_model_probability_moves_no_estimate():
    """Guard: a lone outlier inside model 2's offset budget (300 m, the budget's 1 sigma is 250 m) moves the
    IMM's probability for one epoch; a first version rolled back on that switch and moved the estimate by
    3 m (bench, Filter 3); the rollback waits for the next fix to confirm it."""
    f, (x0, P0, Q1, Q2) = of.flight(12.0)
    t_out = float(f.t_gps[np.searchsorted(f.t_gps, 6.0)])
    runs = [run_filter(f.t_u, f.u, of.streams(f, fault), x0, P0, Q1, Q2, variant="imm", config=of.config(Q2))
            for fault in ({"kind": "outlier", "time": t_out, "magnitude": 300.0},
                          {"kind": "dropout", "start": t_out - 0.01, "end": t_out + 0.01})]
    common = np.isin(runs[0].time, runs[1].time)  # the dropped fix's row is missing from the second grid
    moved = np.linalg.norm(runs[0].x[common, 7:9] - runs[1].x[np.isin(runs[1].time, runs[0].time), 7:9], axis=1)
    assert moved.max() < 0.5, f"{moved.max():.2f} m"


def test_the_undo_along_a_direction_runs_only_when_the_fixes_lean_towards_it():
    """Undoing trades a correction's bias for its noise: worth it iff the window's fixes lean towards the
    fault by more than one standard error (z > 1, estimation.gps_rollback.leaning)."""
    x0, P0 = _state()
    _, _, P_xy, S = _gps_update(x0, P0, np.zeros(2))
    u = np.array([0.6, 0.8])
    a = np.array([-0.8, 0.6])
    sd = np.sqrt(u @ np.linalg.solve(S, u)) ** -1  # one fix's standard error along u
    for nu, undone in ((0.6 * sd * u, True),  # 5 fixes 0.6 sd towards the fault: z = 0.6 sqrt(5) = 1.34
                       (0.4 * sd * u, False),  # z = 0.89: its noise would cost more than its bias
                       (-3.0 * sd * u, False),  # away from the fault: not its pull
                       (5.0 * a, False)):  # across it: z = 0
        rb = Rollback(1.0)
        for k in range(5):
            rb.record(0.2 * k, x0, P_xy, S, nu, GPS)
        assert (rb.take(1.0, along=u) is not None) == undone, (nu, undone)


def test_a_jump_after_good_gps_leaves_the_good_second_before_it(monkeypatch):
    """A fault that begins with a jump (150 m step) pulled nothing in before it: at the IMM's switch the
    second of good fixes before the jump does not lean towards it, and nothing is undone (else only
    along the jump).  Branch ramp undid the whole corrections of that second (held-out track, seed 43:
    1.3 m more at the start of a 25 s jam, drifting to +3 m)."""
    takes = []
    take = Rollback.take

    def spy(self, t, **kw):
        n = len(self._buf)
        out = take(self, t, **kw)
        if n and (kw.get("since") is not None or out is not None):  # the switch's call (or an alarm's undo)
            takes.append((kw.get("along"), out))
        return out

    monkeypatch.setattr(Rollback, "take", spy)
    f, (x0, P0, Q1, Q2) = of.flight(12.0)
    fault = {"kind": "step", "start": 6.0, "end": 12.0, "magnitude": 150.0}
    run_filter(f.t_u, f.u, of.streams(f, fault), x0, P0, Q1, Q2, variant="imm", config=of.config(Q2))
    assert takes, "no switch on the jump"
    across = _direction(np.random.default_rng(0))[:2] @ np.array([[0.0, 1.0], [-1.0, 0.0]])
    for u, out in takes:
        assert u is not None, "the whole corrections undone"
        # the refused fix's innovation is the jump + model 1's error (~2 m of 150): within ~1 deg of it
        assert abs(across @ u) <= 0.05 * np.linalg.norm(u), (across @ u, u)
        assert out is None, "good fixes undone"


def test_a_correction_of_the_velocity_error_states_is_not_turned_into_a_body_velocity_bias():
    """A fix whose gain went into dv only (the velocity-error states): undone through V it would leave a lasting
    opposite bias on V (V does not decay, dv does: a review finding, -0.48 m/s 15 s later); dv keeps it instead."""
    x0, P0 = _state(model.N_STATE_VERR)
    P_xy = np.zeros((model.N_STATE_VERR, 2))
    P_xy[model.VERR.start:model.VERR.start + 2] = np.eye(2)  # the fix correlates with dv_N, dv_E only
    S = 4.0 * np.eye(2)
    rb = Rollback(1.0)
    rb.record(0.0, x0, P_xy, S, np.array([2.0, 0.0]), GPS)
    d, F = rb.take(0.5)
    xu, _ = undo(x0, P0, d, F)
    np.testing.assert_array_equal(xu[model.VEL], x0[model.VEL])
    np.testing.assert_array_equal(xu[model.VERR], x0[model.VERR])
