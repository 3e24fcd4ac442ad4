"""Smoother 4 (the factor graph) on a simulated race: GPS faults do not move its path outside them.

One lap with clean GPS (no jamming window), then the same race with a 2 km outlier and with a
100 m step held 10 s (the scenario's ``gps.faults``, pipeline.sim.faults: the faults draw from their own
random stream, so every other sample of the race is the clean one's).  The robust kernel must reject
the faulty fixes, so
the path outside the fault stays within 1 m of the clean run's (the issue's bar); Smoother 3 moves
by tens of metres on the same step (tested here too, so the test is about a real difference).
"""

import numpy as np
import pytest

from pipeline.io.sensor_specs import SensorSpecs
from pipeline.io.telemetry import telemetry_from_frame
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import simulate_race
from pipeline.sim.scenario import parse_scenario
from pipeline.stages import estimate, graph_variant
from pipeline.stages.results import VARIANT_BY_KEY

MOVE_MAX = 1.0  # m, the bound outside a fault window


OUTLIER = {"kind": "outlier", "time": 20.0, "magnitude": 2000.0}
STEP = {"kind": "step", "start": 15.0, "end": 25.0, "magnitude": 100.0}


def _race(track, faults=()):
    return simulate_race(track, parse_scenario({"gps": {"windows": [], "faults": list(faults)}}), seed=5, laps=1)


@pytest.fixture(scope="module")
def race():
    track = load_track(default_track_path())
    return track, _race(track)


_FAULTED: dict = {}


def _faulted(track, fault):
    """The race with one GPS fault, its telemetry and the fault's window [s] (the stamps it changed)."""
    key = fault["kind"]
    if key not in _FAULTED:
        _FAULTED[key] = _race(track, [fault])
    r = _FAULTED[key]
    t = r.gps["time"][r.gps["fault"] != ""].to_numpy(float)
    return r.telemetry, (float(t.min()), float(t.max()))


def _problem(track, table):
    return estimate.build_problem(telemetry_from_frame(table, track, "test"), None, SensorSpecs())


def _outside(t, window, pad=0.0):
    return (t < window[0] - pad) | (t > window[1] + pad)


@pytest.fixture(scope="module")
def clean(race):
    track, r = race
    return graph_variant.run_graph(_problem(track, r.telemetry), camera=False)


@pytest.mark.parametrize("fault", [OUTLIER, STEP], ids=["outlier_2km", "step_100m"])
def test_a_gps_fault_moves_smoother4_less_than_1_m_outside_its_window(race, clean, fault):
    track, r = race
    table, window = _faulted(track, fault)
    res = graph_variant.run_graph(_problem(track, table), camera=False)
    np.testing.assert_array_equal(res.time[:3], clean.time[:3])
    out = _outside(res.time, window)
    moved = np.linalg.norm(res.x[:, 7:9] - clean.x[:, 7:9], axis=1)
    assert moved[out].max() < MOVE_MAX, (moved[out].max(), res.time[out][np.argmax(moved[out])])
    assert np.all(res.gps_weight[_outside(res.gps_time, window)] > 0.1)  # good fixes keep their weight
    assert np.all(res.gps_weight[~_outside(res.gps_time, window)] < 0.1)  # the faulty ones are rejected
    assert np.all(np.isfinite(res.P_pos)) and np.all(np.linalg.eigvalsh(res.P_pos[:, :2, :2]) > 0)


def test_the_two_filter_smoother_is_moved_by_the_same_step(race):
    """The contrast: Smoother 3 (IMM two-filter) follows a 100 m step by more than 1 m outside it."""
    track, r = race
    table, window = _faulted(track, STEP)
    v = VARIANT_BY_KEY["smoother3"]
    base = estimate.run_variants(_problem(track, r.telemetry), [v])["smoother3"]
    hit = estimate.run_variants(_problem(track, table), [v])["smoother3"]
    moved = np.linalg.norm(hit.x[:, 7:9] - base.x[:, 7:9], axis=1)
    # since the sequential GPS test and the fusion gate it moves 2.9 m (was tens of metres): still over the bar
    assert moved[_outside(hit.time, window)].max() > MOVE_MAX


def test_smoother4_ellipses_cover_the_truth_as_a_0_99_ellipse_should(race, clean):
    """0.99 horizontal ellipses on the clean race: coverage above the 1 % quantile of Binomial(n, 0.99) / n
    with n = T / tau independent samples, tau = 2 s (the decorrelation time of test_tuning_honest)."""
    from scipy.stats import binom, chi2

    _, r = race
    t = r.truth["time"].to_numpy(float)
    t = t[(t >= clean.time[0]) & (t <= clean.time[-1])][::5]
    ne = np.stack([np.interp(t, r.truth["time"], r.truth[c]) for c in ("x_E", "y_E")], axis=1)
    pos = np.stack([np.interp(t, clean.time, clean.x[:, 7 + i]) for i in range(2)], axis=1)
    P = np.stack([np.interp(t, clean.time, clean.P_pos[:, i, j]) for i in range(2) for j in range(2)], 1)
    d = pos - ne
    inside = np.einsum("ki,kij,kj->k", d, np.linalg.inv(P.reshape(-1, 2, 2)), d) <= chi2.ppf(0.99, 2)
    n = int((t[-1] - t[0]) / 2.0)
    assert inside.mean() >= binom.ppf(0.01, n, 0.99) / n, inside.mean()


def test_smoother4_keeps_a_flight_that_ends_in_a_long_gps_gap_with_honest_ellipses(race):
    """The last 15 s without GPS: GTSAM's Marginals refuses this graph ("indeterminate linear system"),
    and Smoother 4 was left out of the run; the banded marginals give the growing ellipses, which hold
    the truth."""
    from scipy.stats import chi2

    track, r = race
    t_end = float(r.telemetry["time"].iloc[-1])
    table, _ = _faulted(track, {"kind": "dropout", "start": t_end - 15.0, "end": t_end + 1.0})
    res = graph_variant.run_graph(_problem(track, table), camera=False)
    t = r.truth["time"].to_numpy(float)
    ne = np.stack([np.interp(res.time, t, r.truth[c]) for c in ("x_E", "y_E")], axis=1)
    d = res.x[:, 7:9] - ne
    gap = res.time > t_end - 15.0
    m = np.einsum("ki,kij,kj->k", d, np.linalg.inv(res.P_pos[:, :2, :2]), d)
    assert np.all(np.isfinite(res.P_pos)) and np.all(np.linalg.eigvalsh(res.P_pos[:, :2, :2]) > 0)
    sigma_end = np.sqrt(np.trace(res.P_pos[-1, :2, :2]))
    # grows in the gap (0.3 m with GPS), bounded by the IMU: ~10 m without the IMU scale error's consider walk,
    # 92 m with it (a walk of the bias states, unbounded over a gap where the physics is bounded: conservative,
    # docs/graph.md "IMU scale error")
    assert 1.0 < sigma_end < 150.0, sigma_end
    assert np.mean(m[gap] <= chi2.ppf(0.99, 2)) >= 0.95


def test_a_camera_fix_given_to_the_wrong_gate_is_rejected_like_a_gps_outlier(race):
    """Smoother 4 + G with the true passages as fixes, then with one of them placed at the next gate
    (the vision's worst mistake): the robust kernel rejects it and the path moves < 1 m outside +-2 s."""
    from pipeline.stages.monte_carlo import fixes_from_truth

    track, r = race
    fixes = fixes_from_truth(r, np.random.default_rng(3))
    tel = telemetry_from_frame(r.telemetry, track, "test")
    good = graph_variant.run_graph(estimate.build_problem(tel, fixes, SensorSpecs()), camera=True)
    bad = fixes.copy()
    k = 3
    bad.loc[k, ["north", "east"]] = fixes.loc[k + 1, ["north", "east"]].to_numpy()  # next gate, ~350 m away
    hit = graph_variant.run_graph(estimate.build_problem(tel, bad, SensorSpecs()), camera=True)
    t_bad = float(bad.loc[k, "time"])
    out = _outside(hit.time, (t_bad, t_bad), pad=2.0)
    moved = np.linalg.norm(hit.x[:, 7:9] - good.x[:, 7:9], axis=1)
    assert moved[out].max() < MOVE_MAX, moved[out].max()
    assert hit.cam_weight[k] < 0.1 and np.all(np.delete(hit.cam_weight, k) > 0.5), hit.cam_weight
    assert np.all(good.cam_weight > 0.5)


def test_gnc_holds_the_camera_fixes_as_known_inliers(race):
    """GNC's inlier threshold is in a factor's own sigma: the camera fixes (0.1-0.5 m) are held as known
    inliers, as every non-GPS factor, instead of being judged by it."""
    from pipeline.stages.monte_carlo import fixes_from_truth

    track, r = race
    tel = telemetry_from_frame(r.telemetry, track, "test")
    res = graph_variant.run_graph(estimate.build_problem(tel, fixes_from_truth(r, np.random.default_rng(3)),
                                                         SensorSpecs()), camera=True, kernel="gnc_gm")
    np.testing.assert_array_equal(res.cam_weight, 1.0)  # judged by GNC they got weights down to 0.08


def test_frozen_fixes_do_not_capture_smoother4():
    """A receiver that repeats its last fix for 8 s (bench_faults' case ``frozen``, seed 1, no camera
    fixes): the residuals grow from zero at 90 m/s, the Gaussian solve stops the path part-way, and
    Geman-McClure started from there kept it (the former default: 76.9 m RMSE inside the fault, 0.99
    coverage 0.00 there).  The default schedule passes through Cauchy first (L2 -> Cauchy -> GM): the
    path stays with the IMU and its ellipses hold the truth."""
    from scipy.stats import chi2

    track = load_track(default_track_path())
    start = 11.852119470242052  # bench_faults' fault time for seed 1
    race = simulate_race(track, parse_scenario({"gps": {"windows": [], "faults": [
        {"kind": "frozen", "start": start, "end": start + 8.0}]}}), seed=1, laps=1)
    res = graph_variant.run_graph(_problem(track, race.telemetry), camera=False)
    t = race.truth["time"].to_numpy(float)
    ne = np.stack([np.interp(res.time, t, race.truth[c]) for c in ("x_E", "y_E")], axis=1)
    d = res.x[:, 7:9] - ne
    inside = (res.time >= start) & (res.time <= start + 8.0)
    assert np.sqrt(np.mean(np.sum(d[inside] ** 2, axis=1))) < 2.0
    m = np.einsum("ki,kij,kj->k", d, np.linalg.inv(res.P_pos[:, :2, :2]), d)
    assert np.mean(m <= chi2.ppf(0.99, 2)) >= 0.97


def test_the_graph_takes_the_jamming_budget_from_the_profile_and_runs_with_the_offset_states_off():
    """``gps_jammed: 0`` switches the filters' offset states off (docs/estimation.md); the graph then keeps its
    own defaults instead of being handed sigma = 0 (which GraphConfig refuses: Smoother 4 raised)."""
    from types import SimpleNamespace

    from estimation.graph.smoother import GraphConfig

    on = graph_variant.offset_config(SimpleNamespace(config=estimate.profile_config("robust", SensorSpecs())))
    assert on == {"gps_offset_sigma": 250.0, "gps_offset_tau": 200.0}
    for specs, profile in ((SensorSpecs(gps_jammed=0.0), "robust"), (SensorSpecs(gps_jam_drift=0.0), "robust"),
                           (SensorSpecs(), "paper")):
        off = graph_variant.offset_config(SimpleNamespace(config=estimate.profile_config(profile, specs)))
        assert off == {}
        GraphConfig(**off)  # no sigma 0 handed over


def test_smoother4_g_ellipses_hold_the_truth_with_camera_fixes():
    """Smoother 4 + G on three one-lap races (seeds 6-8, clean GPS, camera fixes at the true passages with the
    vision's timing and lateral errors): the camera fixes (0.1 m along track) shrink the ellipses, so any
    model error of the IMU factors shows.  With GTSAM's start-of-step rotation of the specific force (0.97 m/s^2
    along track in a 9 g turn at 50 Hz) the coverage was 0.92, 1.00, 0.85 here (old code); the issue's bar is
    0.97, here on every seed."""
    from scipy.stats import chi2

    from pipeline.stages.monte_carlo import fixes_from_truth

    track = load_track(default_track_path())
    cover = []
    for seed in (6, 7, 8):
        r = simulate_race(track, parse_scenario({"gps": {"windows": []}}), seed=seed, laps=1)
        fixes = fixes_from_truth(r, np.random.default_rng(1000 + seed))
        tel = telemetry_from_frame(r.telemetry, track, "test")
        res = graph_variant.run_graph(estimate.build_problem(tel, fixes, SensorSpecs()), camera=True)
        t = r.truth["time"].to_numpy(float)[::5]
        t = t[(t >= res.time[0]) & (t <= res.time[-1])]
        ne = np.stack([np.interp(t, r.truth["time"], r.truth[c]) for c in ("x_E", "y_E")], axis=1)
        est = graph_variant.to_estimate(VARIANT_BY_KEY["smoother4_g"], res, 0.0)
        d = est.position_at(t)[:, :2] - ne
        m = np.einsum("ki,kij,kj->k", d, np.linalg.inv(est.P_pos_at(t)[:, :2, :2]), d)
        cover.append(float(np.mean(m <= chi2.ppf(0.99, 2))))
    assert min(cover) >= 0.97, cover
