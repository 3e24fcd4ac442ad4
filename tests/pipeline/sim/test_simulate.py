"""Guards of the synthetic race (issue 3): physics consistency, passages, sensors, windows, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from estimation import model
from estimation.constants import GRAVITY as G0
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import resolve_windows, simulate_race
from pipeline.sim.scenario import Scenario, parse_scenario

SEED = 7
P_FAIL = 1e-4  # two-sided false-alarm probability of each statistical check


@pytest.fixture(scope="module")
def track():
    return load_track(default_track_path())


@pytest.fixture(scope="module")
def race(track):
    return simulate_race(track, Scenario(), seed=SEED)  # the paper-like 2-lap race


def _check_mean_std(err: np.ndarray, mean: float, std: float, what: str) -> None:
    """Sample mean within a z bound of N(mean, std^2 / n); variance within chi-square bounds."""
    err = np.asarray(err, float)
    n = err.size
    z = stats.norm.ppf(1 - P_FAIL / 2)
    assert abs(err.mean() - mean) < z * std / np.sqrt(n), f"{what}: mean {err.mean():.4g} vs {mean:.4g} (n={n})"
    ratio = np.sum((err - mean) ** 2) / std**2
    lo, hi = stats.chi2.ppf([P_FAIL / 2, 1 - P_FAIL / 2], n)
    assert lo < ratio < hi, f"{what}: std {np.sqrt(ratio / n) * std:.4g} vs configured {std:.4g} (n={n})"


# ---- (1) consistency with eq. (7) ----


def test_rk4_on_true_inputs_stays_within_half_a_metre_at_10_s_and_5_m_after_a_lap(race):
    truth = race.truth
    t = truth["time"].to_numpy()
    u = truth[list(model.INPUT_NAMES[:3]) + ["p", "q", "r"]].to_numpy()
    x_true = truth[list(model.STATE_NAMES)].to_numpy()
    x = x_true[0].copy()
    x[10:16] = 0.0  # noise-free, bias-free inputs
    t_lap = float(race.passages.query("lap == 2 and gate_id == 'G1'")["time"].iloc[0])
    n_lap = int(np.searchsorted(t, t_lap))
    err = np.zeros(n_lap + 1)
    for k in range(n_lap):
        x = model.rk4_step(x, u[k], u[k + 1], t[k + 1] - t[k])
        err[k + 1] = np.linalg.norm(x[model.POS] - x_true[k + 1, model.POS])
    assert np.interp(10.0, t[: n_lap + 1], err) < 0.5
    assert err.max() < 5.0, f"drift {err.max():.2f} m over a lap"


def test_truth_body_velocity_is_ground_velocity_rotated_into_body(race):
    th = race.truth_highrate
    rot = model.rotation_body_to_ned(th[["e0", "e1", "e2", "e3"]].to_numpy())
    v_ned = np.einsum("nij,nj->ni", rot, th[["u", "v", "w"]].to_numpy())
    t = th["time"].to_numpy()
    v_fd = np.gradient(th[["x_E", "y_E", "z_E"]].to_numpy(), t, axis=0)  # central difference
    jerk_max = np.abs(race.trajectory.spline(t, 3)).max()
    bound = 1.5 * (t[1] - t[0]) ** 2 / 6.0 * jerk_max  # truncation error of the central difference
    assert np.abs(v_ned - v_fd)[1:-1].max() < bound


def test_wind_makes_true_airspeed_differ_from_ground_speed(race):
    th = race.truth
    ground = np.linalg.norm(race.trajectory.velocity(th["time"].to_numpy()), axis=1)
    assert np.sqrt(np.mean((th["tas"] - ground) ** 2)) > 1.0
    assert np.abs(th["w"]).max() > 1.0  # angle of attack gives a vertical body velocity


# ---- trajectory envelope ----


def test_trajectory_envelope_speeds_loads_altitudes_and_vertical_turn(race, track):
    fig = race.meta["figures"]
    assert 70.0 <= fig["speed_min"] and fig["speed_max"] <= 100.0
    assert 8.0 <= fig["max_load_g"] <= 10.0
    assert fig["max_altitude"] > 100.0  # the vertical turning maneuver after G9
    assert ((race.passages["altitude"] >= 15.0) & (race.passages["altitude"] <= 25.0)).all()
    assert race.truth_highrate["time"].diff().iloc[1:].max() <= 1.0 / 500.0 + 1e-9


def test_acceleration_and_jerk_are_continuous_and_bounded(race):
    spline = race.trajectory.spline
    interior = spline.t[spline.k + 1 : -spline.k - 1]
    assert spline.k == 5 and np.unique(interior).size == interior.size  # simple knots: C4, jerk continuous
    t = np.arange(race.trajectory.t_start, race.trajectory.t_end, 1e-3)
    # no jerk spikes: a kink in the design would give thousands of m/s^3; a 9 g turn entered in
    # about half a second needs ~ 9 g / 0.5 s and the rotation of 9 g at ~1.2 rad/s ~ 110 m/s^3
    assert np.linalg.norm(spline(t, 3), axis=1).max() < 30.0 * G0


# ---- (2) passages ----


def _crossings(th, gate, normal):
    pos = th[["x_E", "y_E", "z_E"]].to_numpy()
    t = th["time"].to_numpy()
    s = (pos[:, :2] - gate.centre[:2]) @ normal
    k = np.nonzero((s[:-1] < 0.0) & (s[1:] >= 0.0))[0]
    frac = -s[k] / (s[k + 1] - s[k])
    t_c = t[k] + frac * (t[k + 1] - t[k])
    p_c = pos[k] + frac[:, None] * (pos[k + 1] - pos[k])
    along = (gate.line[1] - gate.line[0]) / gate.width
    lateral = (p_c[:, :2] - gate.centre[:2]) @ along
    inside = (np.abs(lateral) < gate.width / 2) & (-p_c[:, 2] > 0) & (-p_c[:, 2] < gate.height)
    return t_c[inside], p_c[inside]


def test_every_gate_of_every_lap_has_exactly_one_passage_between_the_pylons(race, track):
    th = race.truth_highrate
    assert len(race.passages) == len(track.order) * race.laps
    for gid in track.order:
        gate = track.gate(gid)
        t_c, p_c = _crossings(th, gate, track.normal(gid))
        rows = race.passages[race.passages["gate_id"] == gid].sort_values("lap")
        assert len(t_c) == race.laps == len(rows), f"gate {gid}: {len(t_c)} crossings"
        assert (np.abs(rows["lateral"]) < gate.width / 2).all()
        np.testing.assert_allclose(rows["time"].to_numpy(), t_c, atol=1e-3)
        np.testing.assert_allclose(rows[["north", "east", "down"]].to_numpy(), p_c, atol=0.1)


# ---- (3) sensors ----


def test_imu_errors_match_configured_noise_and_biases(race):
    cfg = race.scenario.imu
    tele = race.telemetry.dropna(subset=["ax"]).reset_index(drop=True)
    th = race.truth
    np.testing.assert_allclose(tele["time"], th["time"])
    true = th[["A_x", "A_y", "A_z", "p", "q", "r"]].to_numpy() + th[list(model.STATE_NAMES[10:])].to_numpy()
    err = tele[["ax", "ay", "az", "p", "q", "r"]].to_numpy() - true
    for i, name in enumerate(("ax", "ay", "az", "p", "q", "r")):
        std = cfg.accel_noise if i < 3 else cfg.gyro_noise
        _check_mean_std(err[:, i], 0.0, std, f"imu {name}")
    bias = th[list(model.STATE_NAMES[10:])].to_numpy()
    np.testing.assert_allclose(bias[0], np.r_[cfg.accel_bias, cfg.gyro_bias])
    steps = np.diff(bias, axis=0)
    dt = 1.0 / cfg.rate
    for i in range(6):
        walk = cfg.accel_bias_walk if i < 3 else cfg.gyro_bias_walk
        _check_mean_std(steps[:, i], 0.0, walk * np.sqrt(dt), f"bias walk {i}")


def test_imu_saturates_at_configured_range():
    from pipeline.sim import sensors as sim_sensors

    cfg = Scenario().imu
    n = 200
    f = np.tile([[20.0 * G0, 0.0, -30.0 * G0]], (n, 1))
    w = np.tile([[np.radians(3000.0), 0.0, 0.0]], (n, 1))
    meas, _ = sim_sensors.imu(np.arange(n) / 50.0, f, w, cfg, np.random.default_rng(0))
    assert np.all(meas[:, 0] == cfg.accel_range) and np.all(meas[:, 2] == -cfg.accel_range)
    assert np.all(meas[:, 3] == cfg.gyro_range)


def test_ahrs_noise_matches_and_slow_error_builds_only_in_sustained_high_g(race):
    cfg = race.scenario.ahrs
    tele, th = race.telemetry.dropna(subset=["roll"]), race.truth
    sel = th["ahrs_err_roll"].notna().to_numpy()
    euler = model.quaternion_to_euler(th.loc[sel, ["e0", "e1", "e2", "e3"]].to_numpy())
    slow = th.loc[sel, ["ahrs_err_roll", "ahrs_err_pitch", "ahrs_err_yaw"]].to_numpy()
    err = np.angle(np.exp(1j * (tele[["roll", "pitch", "yaw"]].to_numpy() - euler - slow)))
    for i, name in enumerate(("roll", "pitch", "yaw")):
        _check_mean_std(err[:, i], 0.0, np.radians(cfg.noise[i]), f"ahrs {name}")
    t = th.loc[sel, "time"].to_numpy()
    assert np.abs(slow[t < race.passages["time"].iloc[1]]).max() < 1e-6  # no error before any high-g
    peak = np.abs(slow).max(axis=0)
    assert np.all(peak <= np.abs(np.radians(cfg.turn_error)) + 1e-12)
    assert np.all(peak > 0.3 * np.abs(np.radians(cfg.turn_error)))  # the high-g turn is sustained


def test_baro_and_pitot_errors_match_configuration(race):
    tele, th = race.telemetry, race.truth
    cb, ct = race.scenario.baro, race.scenario.tas
    imu_rows = tele.dropna(subset=["ax"]).reset_index(drop=True)
    drift = th["baro_drift"].to_numpy()
    np.testing.assert_allclose(drift, cb.offset + cb.drift * th["time"].to_numpy())
    _check_mean_std(imu_rows["baro_alt"] - (-th["z_E"]) - drift, 0.0, cb.noise, "baro")
    _check_mean_std(imu_rows["tas"] - th["tas"], ct.bias, ct.noise, "tas")


def test_gps_noise_outside_and_bias_dropouts_outliers_inside_unreliable_windows(race, track):
    g, cfg = race.gps, race.scenario.gps
    u = cfg.unreliable
    err = g[["meas_north", "meas_east", "meas_down"]].to_numpy() - g[["north", "east", "down"]].to_numpy()
    bias = g[["bias_north", "bias_east", "bias_down"]].to_numpy()
    inside, drop, outl = g["unreliable"].to_numpy(), g["dropout"].to_numpy(), g["outlier"].to_numpy()
    ok = ~inside & ~drop
    _check_mean_std(err[ok, 0], 0.0, cfg.noise, "gps north")
    _check_mean_std(err[ok, 1], 0.0, cfg.noise, "gps east")
    _check_mean_std(err[ok, 2], 0.0, cfg.alt_noise, "gps alt")
    assert np.all(bias[~inside] == 0.0)
    mag = np.linalg.norm(bias[inside, :2], axis=1)
    assert mag.min() >= u.bias_min - 1e-9 and mag.max() <= u.bias_max + 1e-9
    clean = inside & ~drop & ~outl
    _check_mean_std((err - bias)[clean, :2].ravel(), 0.0, np.hypot(cfg.noise, u.noise), "gps jammed noise")
    # outliers are drawn independently of dropouts and only reported on fixes that exist
    checks = ((drop[inside], u.dropout, "dropouts"), (outl[inside], u.outlier * (1 - u.dropout), "outliers"))
    for flag, p, what in checks:
        lo, hi = stats.binom.ppf([P_FAIL / 2, 1 - P_FAIL / 2], flag.size, p)
        assert lo <= flag.sum() <= hi, f"{what}: {flag.sum()} of {flag.size}"
    jump = np.linalg.norm((err - bias)[outl, :2], axis=1)
    assert np.all(jump > u.outlier_min - 6 * u.noise)
    assert not np.any(drop[~inside])  # nominal dropout probability is 0 in the paper-like scenario
    # the telemetry table carries exactly these fixes as lat/lon
    tele = race.telemetry.dropna(subset=["gps_lat"])
    ned = track.origin.to_ned(tele["gps_lat"].to_numpy(), tele["gps_lon"].to_numpy(), tele["gps_alt"].to_numpy())
    np.testing.assert_allclose(ned, g.loc[~drop, ["meas_north", "meas_east", "meas_down"]].to_numpy(), atol=1e-3)


def test_unreliable_windows_are_where_the_paper_like_scenario_puts_them(race, track):
    p = race.passages.set_index(["lap", "gate_id"])["time"]
    w = race.unreliable_gps
    assert len(w) == 2
    assert w[0]["start"] == p[(1, "G5")] and w[0]["end"] == p[(1, "G8")]
    assert w[1]["start"] == p[(2, "G5")] and w[1]["end"] == race.truth["time"].iloc[-1]  # no lap 3: to the end
    t = race.gps["time"].to_numpy()
    expected = ((t >= w[0]["start"]) & (t <= w[0]["end"])) | ((t >= w[1]["start"]) & (t <= w[1]["end"]))
    np.testing.assert_array_equal(race.gps["unreliable"].to_numpy(), expected)
    assert race.meta["unreliable_gps"] == w


def test_time_windows_and_one_lap_race_keep_what_applies(race, track):
    windows = [
        {"start": 10.0, "end": 20.0},
        {"from_gate": "G9", "to_gate": "G2", "lap": 1},
        {"from_gate": "G5", "to_gate": "G1", "lap": 2},
    ]
    sc = parse_scenario({"gps": {"windows": windows}})
    one_lap = race.passages[race.passages["lap"] == 1]
    w = resolve_windows(sc, track, one_lap, 40.0)
    assert [(x["start"], x["end"]) for x in w] == [(10.0, 20.0), (float(one_lap["time"].iloc[8]), 40.0)]
    w2 = resolve_windows(sc, track, race.passages, 90.0)
    p = race.passages.set_index(["lap", "gate_id"])["time"]
    assert w2[1]["end"] == p[(2, "G2")]  # G2 comes before G9 in the lap: the next lap's G2


def test_gps_stamps_are_offset_from_the_imu_stamps(race):
    tele = race.telemetry
    gps_rows = tele[tele["gps_lat"].notna()]
    assert gps_rows["ax"].isna().all()  # own rows: the GPS is not synchronous with the IMU
    offset = np.mod(gps_rows["time"].to_numpy(), 1.0 / race.scenario.imu.rate)
    np.testing.assert_allclose(offset, race.scenario.gps.time_offset, atol=1e-9)
    assert tele["time"].is_monotonic_increasing


def test_default_windows_fit_a_track_with_other_gate_names(race, track):
    """The default scenario names gates by position (#5 .. #8), so any track's ids work."""
    import dataclasses

    from pipeline.errors import RacepathError

    rename = {g: f"R{i + 1}" for i, g in enumerate(track.order)}
    other = dataclasses.replace(track, gates={rename[k]: v for k, v in track.gates.items()},
                                order=tuple(rename[g] for g in track.order))
    passages = race.passages.assign(gate_id=race.passages["gate_id"].map(rename))
    mine = resolve_windows(Scenario(), other, passages, 90.0)
    ref = resolve_windows(Scenario(), track, race.passages, 90.0)
    assert [(w["start"], w["end"]) for w in mine] == [(w["start"], w["end"]) for w in ref]
    assert mine[0]["from_gate"] == "R5" and mine[1]["to_gate"] == "R1"
    bad = parse_scenario({"gps": {"windows": [{"from_gate": "#10", "to_gate": "#1", "lap": 1}]}})
    with pytest.raises(RacepathError, match=r"gps.windows\[0\].from_gate.*#1 to #9"):
        resolve_windows(bad, track, race.passages, 90.0)
