"""GPS fault injection (pipeline/sim/faults.py) and the robust filter against each fault type."""

import re

import numpy as np
import pytest

from estimation import measurements as ms
from estimation.filters import FilterConfig, run_filter
from pipeline.errors import RacepathError
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.faults import HDOP_NOMINAL, SATS_JAMMED, apply_faults, parse_faults
from pipeline.sim.race import simulate_race
from pipeline.sim.scenario import parse_scenario
from tests.support.est_flight import SIG_GPS, filter_setup, make_flight

FAULTS = [
    {"kind": "outlier", "time": 6.0, "magnitude": 2000.0},
    {"kind": "step", "start": 9.0, "end": 11.0, "magnitude": 80.0},
    {"kind": "ramp", "start": 13.0, "end": 17.0, "magnitude": 100.0, "ramp": 3.0},
    {"kind": "frozen", "start": 19.0, "end": 21.0},
    {"kind": "dropout", "start": 23.0, "end": 25.0},
    {"kind": "late", "start": 27.0, "end": 29.0, "delay": 0.5},
    {"kind": "jam", "start": 31.0, "end": 33.0, "magnitude": 40.0, "reported": True},
    {"kind": "jam", "start": 34.0, "end": 36.0, "magnitude": 40.0},
]


@pytest.fixture(scope="module")
def faulty_race():
    sc = parse_scenario({"gps": {"windows": [], "faults": FAULTS}})
    return simulate_race(load_track(default_track_path()), sc, seed=3, laps=1)


def _err(g, sel):
    return np.hypot(g["meas_north"] - g["north"], g["meas_east"] - g["east"])[sel].to_numpy()


def test_each_fault_kind_does_what_the_scenario_says(faulty_race):
    g, traj = faulty_race.gps, faulty_race.trajectory
    kind = g["fault"].to_numpy(str)
    assert (kind == "outlier").sum() == 1 and _err(g, kind == "outlier")[0] > 1990.0
    assert np.all(np.abs(_err(g, kind == "step") - 80.0) < 15.0)
    ramp = _err(g, kind == "ramp")
    assert ramp[0] < 15.0 and ramp[-1] > 85.0  # grows from 0 to the magnitude
    frozen = g.loc[kind == "frozen", ["meas_north", "meas_east"]].to_numpy()
    assert np.all(frozen == frozen[0])  # the same fix repeated
    assert np.all(np.isnan(g.loc[kind == "dropout", "meas_north"]))
    late = g[kind == "late"]
    lag = traj.position(late["time"].to_numpy() - 0.5)[:, :2]
    assert np.median(np.hypot(*(late[["meas_north", "meas_east"]].to_numpy() - lag).T)) < 6.0
    assert _err(g, kind == "jam").mean() > 30.0
    tel = faulty_race.telemetry.set_index("time")
    t_jam = g.loc[kind == "jam", "time"].to_numpy()
    reported = tel.loc[t_jam, "gps_hdop"].to_numpy()
    assert np.all(reported[t_jam <= 33.0] > 5 * HDOP_NOMINAL)  # the receiver shows the first jam
    assert np.all(tel.loc[t_jam[t_jam <= 33.0], "gps_sats"] == SATS_JAMMED)
    assert np.all(reported[t_jam >= 34.0] == HDOP_NOMINAL)  # ... not the second


def test_faults_do_not_change_the_other_noise():
    track = load_track(default_track_path())
    a = simulate_race(track, parse_scenario({"gps": {"windows": []}}), seed=3, laps=1)
    b = simulate_race(track, parse_scenario({"gps": {"windows": [], "faults": FAULTS[:2]}}), seed=3, laps=1)
    cols = ["ax", "p", "roll", "baro_alt", "tas"]
    imu = [r.telemetry.dropna(subset=["ax"])[cols].to_numpy() for r in (a, b)]
    np.testing.assert_array_equal(imu[0], imu[1])


def _apply(fault, t, meas):
    def position(tt):
        return np.column_stack([10.0 * np.asarray(tt), -3.0 * np.asarray(tt), np.full(len(tt), -20.0)])

    return apply_faults(t, meas, position, 1.0, parse_faults([fault], "test", "faults"), np.random.default_rng(0))


def test_a_fault_moves_exactly_the_fixes_of_its_window_by_its_size():
    """On a noiseless 5 Hz path: a step moves the fixes in [start, end] by its magnitude, one direction, and
    no other; a ramp grows linearly over ``ramp`` s then holds; an outlier moves one fix; a dropout removes
    and a frozen receiver repeats the fixes of its window."""
    t = np.round(np.arange(0.0, 30.0, 0.2), 6)
    meas = np.column_stack([10.0 * t, -3.0 * t, np.full(len(t), -20.0)])
    inside = (t >= 10.0) & (t <= 15.0)
    moved = _apply({"kind": "step", "start": 10.0, "end": 15.0, "magnitude": 100.0}, t, meas).measured - meas
    np.testing.assert_allclose(np.linalg.norm(moved[inside], axis=1), 100.0)
    np.testing.assert_allclose(moved[inside], np.broadcast_to(moved[inside][0], moved[inside].shape))
    assert np.all(moved[inside][:, 2] == 0.0) and np.all(moved[~inside] == 0.0)  # horizontal, only the window
    fg = _apply({"kind": "ramp", "start": 10.0, "end": 20.0, "magnitude": 141.0, "ramp": 3.0}, t, meas)
    window = (t >= 10.0) & (t <= 20.0)
    size = np.linalg.norm(fg.measured - meas, axis=1)
    np.testing.assert_allclose(size[window], 141.0 * np.clip((t[window] - 10.0) / 3.0, 0.0, 1.0), atol=1e-9)
    assert np.all(size[~window] == 0.0)
    size = np.linalg.norm(_apply({"kind": "outlier", "time": 7.01, "magnitude": 2000.0}, t, meas).measured - meas,
                          axis=1)
    assert np.sum(size > 0.0) == 1 and size[np.argmin(np.abs(t - 7.01))] == pytest.approx(2000.0)
    gone = _apply({"kind": "dropout", "start": 10.0, "end": 15.0}, t, meas).measured
    assert np.all(np.isnan(gone[inside])) and np.all(np.isfinite(gone[~inside]))
    stuck = _apply({"kind": "frozen", "start": 10.0, "end": 15.0}, t, meas).measured
    np.testing.assert_array_equal(stuck[inside], np.broadcast_to(meas[np.flatnonzero(inside)[0] - 1],
                                                                 stuck[inside].shape))


@pytest.mark.parametrize("bad, key", [
    ({"kind": "spoof", "start": 1, "end": 2}, "gps.faults[0].kind"),
    ({"kind": "step", "start": 3, "end": 2}, "gps.faults[0].end"),
    ({"kind": "outlier", "start": 3, "end": 4}, "gps.faults[0]"),
    ({"kind": "jam", "start": 1, "end": 2, "reported": "yes"}, "gps.faults[0].reported"),
    ({"kind": "step", "start": 1, "end": 2, "size": 3}, "gps.faults[0].size"),
])
def test_a_bad_fault_is_one_error_naming_its_key(bad, key):
    with pytest.raises(RacepathError, match=re.escape(f"sc.yaml: key '{key}")):
        parse_scenario({"gps": {"faults": [bad]}}, "sc.yaml")


# ---- the filter against each fault type: the robust filter (gate + HDOP) stays on the path, the paper's follows

@pytest.fixture(scope="module")
def flight():
    f = make_flight(12.0, seed=5)
    return f, filter_setup(f, seed=6)


def _run(f, setup, fault, robust):
    x0, P0, Q1, Q2 = setup
    pos3 = np.column_stack([f.gps, np.zeros(len(f.gps))])

    def position(t):
        return np.column_stack([f.truth_fn(np.asarray(t))[:, 7:9], np.zeros(len(t))])

    fg = apply_faults(f.t_gps, pos3, position, SIG_GPS, parse_faults([fault], "test", "faults"),
                      np.random.default_rng(0))
    ok = np.all(np.isfinite(fg.measured[:, :2]), axis=1)
    sigma = SIG_GPS * np.maximum(fg.hdop / HDOP_NOMINAL, 1.0) if robust else np.full(len(f.t_gps), SIG_GPS)
    streams = f.streams(gps=False) + [ms.gps_stream(f.t_gps[ok], fg.measured[ok, :2],
                                                    sigma[ok, None, None] ** 2 * np.eye(2))]
    cfg = FilterConfig(gate_sigma=5.0) if robust else FilterConfig()
    res = run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, config=cfg)
    err = np.linalg.norm(res.x[:, 7:9] - f.truth_fn(res.time)[:, 7:9], axis=1)
    return res, err


@pytest.mark.parametrize("fault", [
    {"kind": "step", "start": 4.0, "end": 7.0, "magnitude": 50.0},
    {"kind": "ramp", "start": 4.0, "end": 8.0, "magnitude": 50.0, "ramp": 3.0},
    {"kind": "frozen", "start": 4.0, "end": 7.0},
    {"kind": "late", "start": 4.0, "end": 7.0, "delay": 0.5},
    {"kind": "jam", "start": 4.0, "end": 7.0, "magnitude": 30.0, "reported": True},
    {"kind": "jam", "start": 4.0, "end": 7.0, "magnitude": 30.0, "reported": False},
], ids=["step", "ramp", "frozen", "late", "jam_reported", "jam_silent"])
def test_the_robust_filter_stays_on_the_path_through_a_gps_fault(flight, fault):
    f, setup = flight
    res, err = _run(f, setup, fault, robust=True)
    _, err_paper = _run(f, setup, fault, robust=False)
    inside = (res.time >= fault["start"]) & (res.time <= fault["end"])
    after = res.time >= fault["end"] + 2.0
    # the aided dead reckoning of this flight holds ~1 m over a few seconds (GPS 2 m, TAS 0.5 m/s)
    assert err[inside].max() < 3.0, f"robust: {err[inside].max():.1f} m inside the fault"
    assert err[after].max() < 3.0  # back on GPS after it, no lock-out
    assert err_paper[inside].max() > 10.0  # the paper's UKF follows the fault (today's code)


def test_the_robust_filter_recovers_after_a_gps_dropout(flight):
    f, setup = flight
    fault = {"kind": "dropout", "start": 3.0, "end": 9.0}
    res, err = _run(f, setup, fault, robust=True)
    assert not np.any((res.innovations["gps"].time > 3.0) & (res.innovations["gps"].time < 9.0))
    assert err[res.time >= 10.0].max() < 3.0
    assert res.rejected["gps"] == 0  # the first fix after the gap is consistent with the grown covariance
