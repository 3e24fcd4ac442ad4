"""Glue from telemetry to the estimation API: initial state, streams, and result conversion."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from estimation import model
from pipeline.errors import RacepathError
from pipeline.io.sensor_specs import SensorSpecs
from pipeline.stages import estimate
from pipeline.stages.results import VARIANT_BY_KEY, Signal
from tests.support.est_flight import SIG_GPS, make_flight


@pytest.fixture(scope="module")
def flight():
    f = make_flight(duration=6.0, seed=3)
    tel = SimpleNamespace(imu=Signal(f.t_u, f.u), ahrs=Signal(f.t_u, f.euler), tas=Signal(f.t_u, f.tas),
                          baro=Signal(f.t_u, f.baro), gps=Signal(f.t_gps, f.gps), source="flight")
    return f, tel


def test_initial_state_from_first_samples_is_within_sensor_noise_of_truth(flight):
    f, tel = flight
    x0 = estimate.initial_state(tel, f.t_u[0])
    truth = f.truth[0]
    # position: a quadratic fit of ~10 fixes of sigma 2 m at its end point has sigma ~ 1.7 sigma_gps
    assert np.linalg.norm(x0[7:9] - truth[7:9]) < 4 * 1.7 * SIG_GPS
    # velocity: a line fit's slope over 2 s of 2 m noise has sigma ~ 0.9 m/s per axis, plus the
    # turn's chord error the heading correction leaves (the flight turns at ~0.2 rad/s)
    ned_err = model.rotation_body_to_ned(truth[model.QUAT]) @ truth[model.VEL] - \
        model.rotation_body_to_ned(x0[model.QUAT]) @ x0[model.VEL]
    assert np.linalg.norm(ned_err[:2]) < 4.0
    # attitude from the AHRS sample: within a few AHRS sigmas (0.5 deg)
    dot = abs(float(x0[model.QUAT] @ truth[model.QUAT]))
    assert 2 * np.degrees(np.arccos(min(dot, 1.0))) < 2.5


def test_filter_and_smoother_results_convert_to_estimates_on_the_same_grid(flight):
    f, tel = flight
    fixes = pd.DataFrame({"time": [2.0, 4.0], "north": f.truth_fn([2.0, 4.0])[:, 7],
                          "east": f.truth_fn([2.0, 4.0])[:, 8], "cov_nn": 1.0, "cov_ne": 0.0, "cov_ee": 1.0})
    problem = estimate.build_problem(tel, fixes, SensorSpecs())
    out = estimate.run_variants(problem, [VARIANT_BY_KEY["filter1_g"], VARIANT_BY_KEY["smoother1_g"]])
    fil, smo = out["filter1_g"], out["smoother1_g"]
    assert np.array_equal(fil.time, smo.time)
    assert fil.P_pos.shape == (len(fil.time), 3, 3) and np.all(np.isfinite(smo.x))
    assert "camera" in fil.innovations and len(fil.innovations["camera"].time) == 2
    # the smoother uses all the data: no larger position variance than the filter anywhere
    assert np.all(np.trace(smo.P_pos, axis1=1, axis2=2) <= np.trace(fil.P_pos, axis1=1, axis2=2) * (1 + 1e-9))


def test_plus_g_variants_without_fixes_is_a_clear_error(flight):
    _, tel = flight
    problem = estimate.build_problem(tel, None, SensorSpecs())
    with pytest.raises(RacepathError, match="camera fixes"):
        estimate.run_variants(problem, [VARIANT_BY_KEY["filter1_g"]])


def test_paper_profile_is_the_papers_filter_and_robust_gates_with_the_jamming_budget():
    from estimation.filters import FilterConfig

    specs = SensorSpecs()
    assert estimate.profile_config("paper", specs) == {}
    cfg = FilterConfig(**estimate.profile_config("robust", specs))
    assert cfg.gate_sigma == specs.innovation_gate == 5.0
    assert cfg.imm_gps_scale == pytest.approx((specs.gps_jammed_noise / specs.gps) ** 2)  # model 2's white part
    sigma, tau = cfg.gps_offset  # ... and its offset: Gauss-Markov of the jamming budget
    assert sigma == specs.gps_jammed and tau == pytest.approx(2 * specs.gps_jammed**2 / specs.gps_jam_drift**2)
    assert FilterConfig(**estimate.profile_config("paper", specs)).gps_offset is None
    assert cfg.imm_evidence == "all" and cfg.backward_imm_prior == "forward"
    with pytest.raises(RacepathError, match="profile 'fast'"):
        estimate.profile_config("fast", specs)
    assert estimate.profile_config("robust", SensorSpecs(gps_jammed=0.0))["gps_offset"] is None  # 0: states off
    with pytest.raises(RacepathError, match="gps_jammed_noise"):
        estimate.profile_config("robust", SensorSpecs(gps_jammed_noise=0.0))


class _Raw:
    def __init__(self, **cols):
        self.cols = cols
        self.names = list(cols)

    def column(self, name):
        return np.asarray(self.cols[name], dtype=float)


def test_robust_gps_sigma_follows_the_receivers_hdop_and_drops_fixes_without_a_solution(flight):
    _, tel = flight
    n = len(tel.gps.time)
    hdop = np.full(n, 0.9)
    hdop[5:10] = 4.5  # a jam the receiver reports
    sats = np.full(n, 14.0)
    sats[12] = 3  # no 3-D solution
    tel2 = SimpleNamespace(**vars(tel), gps_raw=_Raw(gps_lat=np.zeros(n), gps_lon=np.zeros(n), gps_hdop=hdop,
                                                      gps_sats=sats))
    specs = SensorSpecs()
    sig = estimate.gps_sigmas(tel2, specs)
    np.testing.assert_allclose(sig[:5], specs.gps)  # below the nominal HDOP: the open-sky figure
    np.testing.assert_allclose(sig[5:10], specs.gps * 4.5)
    assert np.isnan(sig[12])
    robust = estimate.build_problem(tel2, None, specs, "robust")
    gps = next(s for s in robust.streams if s.name == "gps")
    np.testing.assert_allclose(gps.R[7], (specs.gps * 4.5) ** 2 * np.eye(2))
    paper = estimate.build_problem(tel2, None, specs, "paper")
    np.testing.assert_allclose(next(s for s in paper.streams if s.name == "gps").R[7], specs.gps**2 * np.eye(2))


def test_a_factor_graph_that_gtsam_cannot_solve_leaves_out_smoother4_only(flight, monkeypatch, capsys):
    monkeypatch.delenv("RACEPATH_QUIET", raising=False)  # a batch task run in this process sets it (batch._guarded)
    f, tel = flight
    problem = estimate.build_problem(tel, pd.DataFrame(), SensorSpecs())

    def indeterminate(*args, **kwargs):
        raise RuntimeError("\nIndeterminate linear system detected while working near variable x830")

    monkeypatch.setattr(estimate.graph_variant, "run_graph", indeterminate)
    out = estimate.run_variants(problem, [VARIANT_BY_KEY["filter1"], VARIANT_BY_KEY["smoother4"]])
    assert list(out) == ["filter1"]
    assert "Smoother 4 failed and is left out: GTSAM: Indeterminate linear system" in capsys.readouterr().err
    with pytest.raises(RacepathError, match="no variant could be estimated"):
        estimate.run_variants(problem, [VARIANT_BY_KEY["smoother4"]])


def test_robust_vertical_variance_holds_the_baro_offset_and_drift_the_paper_profile_keeps_its_budget(flight):
    f, tel = flight
    specs = SensorSpecs()
    # a baro zeroed 1 sigma off (specs.baro_offset) drifting at 1 sigma (specs.baro_drift): one error per
    # flight, which the white budget sigma^2 = noise^2 + offset^2 + ... at 50 Hz averaged away
    offset = specs.baro_offset + specs.baro_drift * (f.t_u - f.t_u[0])
    biased = SimpleNamespace(**{**vars(tel), "baro": Signal(f.t_u, f.baro + offset)})
    robust = estimate.build_problem(biased, None, specs)
    paper = estimate.build_problem(biased, None, specs, profile="paper")
    baro_R = {p.profile: next(s for s in p.streams if s.name == "baro").R[0, 0, 0] for p in (robust, paper)}
    assert baro_R["robust"] == pytest.approx(specs.baro**2)
    assert baro_R["paper"] == pytest.approx(specs.baro_sigma(float(f.t_u[-1] - f.t_u[0])) ** 2, rel=1e-4)
    est = estimate.run_variants(robust, [VARIANT_BY_KEY["filter1"], VARIANT_BY_KEY["smoother1"]])
    for e in est.values():
        late = e.time >= 2.0
        err_z = e.position[late, 2] - f.truth_fn(e.time[late])[:, 9]
        sig_z = np.sqrt(e.P_pos[late, 2, 2])
        assert np.all(sig_z**2 >= specs.baro_bias_variance(e.time[late] - e.time[0]))  # never below the slow error
        assert np.all(np.abs(err_z) < 2.576 * sig_z)  # inside the 0.99 interval at every step


def test_the_report_counts_the_rows_the_smoothers_fusion_gate_left_unfused(flight):
    from pipeline.stages.report import rejections_markdown

    _, tel = flight
    out = estimate.run_variants(estimate.build_problem(tel, None, SensorSpecs()),
                                [VARIANT_BY_KEY["filter1"], VARIANT_BY_KEY["smoother1"]])
    assert out["filter1"].fusion_unfused is None
    assert out["smoother1"].fusion_unfused == 0  # a consistent flight: every row fused
    table = rejections_markdown(out)
    assert "fusion: rows not fused" in table and f"0 of {len(out['smoother1'].time)}" in table


def test_robust_profile_carries_the_wind_states_and_the_paper_profile_keeps_the_papers_16(flight, tmp_path):
    from estimation.filters import FilterConfig, paper_Q2
    from pipeline.io.estimates import write_estimate

    _, tel = flight
    specs = SensorSpecs()
    paper = estimate.build_problem(tel, None, specs, "paper")
    robust = estimate.build_problem(tel, None, specs, "robust")
    # the paper profile: 16 states, the paper's Q2 and P0 bias block from the specs, TAS R with the wind budget
    assert paper.x0.shape == (16,) and paper.P0.shape == (16, 16) and "Q2" not in paper.config
    assert "velocity_error" not in paper.config  # the paper's model: no velocity-error states
    tas_paper = next(s for s in paper.streams if s.name == "tas")
    assert tas_paper.R[0, 0, 0] == pytest.approx(specs.tas**2 + specs.tas_wind_sigma() ** 2)
    # robust: the wind appended at 16-17 and the velocity error at 18-20, everything before them unchanged
    assert robust.x0.shape == (21,) and np.array_equal(robust.x0[:16], paper.x0) and not robust.x0[16:].any()
    assert np.array_equal(robust.P0[:16, :16], paper.P0)
    np.testing.assert_allclose(np.diag(robust.P0)[16:18], specs.wind_speed**2)
    sigma_v = specs.velocity_error(estimate.median_airspeed(tel))[0]
    np.testing.assert_allclose(np.diag(robust.P0)[18:], sigma_v**2)
    assert robust.config["velocity_error"] == pytest.approx((sigma_v, specs.manoeuvre_time))
    Q2 = FilterConfig(**robust.config).Q2
    # ... and the paper's Q2 but the kinematic channels (u, v, w; quaternion; x_E, y_E, z_E: estimate.robust_Q2,
    # the specs' physics at the log's median airspeed)
    spec = list(range(0, 10))
    assert np.array_equal(Q2[10:16, 10:16], paper_Q2()[10:16, 10:16])
    np.testing.assert_allclose(Q2[:16, :16][np.ix_(spec, spec)],
                               estimate.robust_Q2(specs)[np.ix_(spec, spec)])
    assert np.all(np.diag(Q2)[[7, 8]] < 0.2 * np.diag(paper_Q2())[[7, 8]])  # a floor against 25 m^2/s
    np.testing.assert_allclose(np.diag(Q2)[16:18], specs.wind_walk**2 * FilterConfig.q2_period)
    assert not Q2[18:].any()  # the velocity error's noise comes with its exact step
    # TAS R: the pitot's noise and the gusts the wind states do not follow, not the steady wind
    tas_robust = next(s for s in robust.streams if s.name == "tas")
    gust = specs.tas_gust_sigma(float(np.median(tel.tas.values)), 1.0 / np.median(np.diff(tel.tas.time)))
    assert tas_robust.R[0, 0, 0] == pytest.approx(specs.tas**2 + gust**2)
    windier = SensorSpecs(wind_speed=15.0)
    tas_of = {p: next(s for s in estimate.build_problem(tel, None, windier, p).streams if s.name == "tas").R[0, 0, 0]
              for p in ("paper", "robust")}
    assert tas_of["robust"] == tas_robust.R[0, 0, 0] and tas_of["paper"] > tas_paper.R[0, 0, 0]
    out = estimate.run_variants(robust, [VARIANT_BY_KEY["filter1"], VARIANT_BY_KEY["smoother1"]])
    for est in out.values():
        assert est.x.shape[1] == 18 and est.wind.shape == (len(est.time), 2) and est.P_wind.shape[1:] == (2, 2)
        frame = pd.read_parquet(write_estimate(tmp_path, est))
        assert {"w_N", "w_E", "P_wNwN", "P_wNwE", "P_wEwE"} <= set(frame.columns)
        assert np.all(np.isfinite(frame.to_numpy(float)))
    smo = out["smoother1"]
    assert np.all(np.diagonal(smo.P_wind, axis1=1, axis2=2) <= np.diagonal(out["filter1"].P_wind, axis1=1, axis2=2)
                  * (1 + 1e-9))


def test_the_median_airspeed_counts_only_flight_not_taxiing():
    """A real log starts and ends on the ground: 6 min of taxi and run-up at 0-8 m/s, 4 min of flight at 70-90 m/s.
    The robust Q2's velocity error scales with the speed flown (before: the median of every sample, 6 m/s here,
    gave a velocity error 13x too small); a log that never flies is taken whole; GPS speed when there is no pitot."""
    rng = np.random.default_rng(0)
    ground, air = rng.uniform(0.0, 8.0, 360 * 50), rng.uniform(70.0, 90.0, 240 * 50)
    t = np.arange(ground.size + air.size) / 50.0
    speed = np.concatenate([ground[: ground.size // 2], air, ground[ground.size // 2:]])
    empty = Signal(np.empty(0), np.empty((0, 2)))
    tel = SimpleNamespace(tas=Signal(t, speed[:, None]), gps=empty)
    assert estimate.median_airspeed(tel) == pytest.approx(80.0, abs=1.0)
    tel = SimpleNamespace(tas=Signal(t[:1000], ground[:1000, None]), gps=empty)
    assert estimate.median_airspeed(tel) == pytest.approx(np.median(ground[:1000]))
    north = np.concatenate([[0.0], np.cumsum(speed[:-1] / 50.0)])[::10]
    gps = Signal(t[::10], np.column_stack([north, 0 * north]))
    tel = SimpleNamespace(tas=Signal(np.empty(0), np.empty((0, 1))), gps=gps)
    assert estimate.median_airspeed(tel) == pytest.approx(80.0, abs=1.0)


def test_a_filter_run_beside_its_smoother_keeps_its_own_covariance(flight):
    """The smoother is written over the forward run's covariance buffer (estimate._smoothed): the filter's
    Estimate, made first, holds copies (a view of the buffer would hold the smoothed covariance)."""
    _, tel = flight
    problem = estimate.build_problem(tel, None, SensorSpecs())
    both = estimate.run_variants(problem, [VARIANT_BY_KEY["filter1"], VARIANT_BY_KEY["smoother1"]])
    alone = estimate.run_variants(problem, [VARIANT_BY_KEY["filter1"]])["filter1"]
    np.testing.assert_array_equal(both["filter1"].P_pos, alone.P_pos)
    np.testing.assert_array_equal(both["filter1"].P_wind, alone.P_wind)
    assert not np.allclose(both["filter1"].P_pos, both["smoother1"].P_pos)


def test_a_log_that_starts_mid_manoeuvre_gets_the_velocity_at_its_start():
    """Logs cut anywhere in a race (40 starts over a lap, clean GPS): the initial velocity and position from the GPS
    fit after the IMU's displacement over the window is taken off.  Before (a straight line turned by the heading
    change): 6.7 m/s RMS (max 19.8) and 4.1 m; measured now 2.1 m/s (max 4.4) and 2.0 m.  The bars: the velocity
    P0's 1 sigma per axis (the paper's 5 Q2: 2.2 m/s, 3.8 m/s in 3-D) and 3 m."""
    import dataclasses

    from estimation.filters import FilterConfig
    from pipeline.io.telemetry import telemetry_from_frame
    from pipeline.io.track import default_track_path, load_track
    from pipeline.sim.race import simulate_race
    from pipeline.sim.scenario import Scenario

    track = load_track(default_track_path())
    clean = dataclasses.replace(Scenario(), gps=dataclasses.replace(Scenario().gps, windows=()))
    race = simulate_race(track, clean, seed=5, laps=1)
    tel_all = telemetry_from_frame(race.telemetry, track, "race")
    truth = race.truth
    ev, ep = [], []
    for start in np.arange(2.0, 30.0, 0.7):
        tel = tel_all.between(start, start + 10.0)
        t0 = max(tel.imu.time[0], tel.ahrs.time[0], tel.baro.time[0], tel.gps.time[0])
        x0 = estimate.initial_state(tel, t0)
        k = int(np.searchsorted(truth["time"].to_numpy(), t0))
        ev.append(np.linalg.norm(x0[model.VEL] - truth[["u", "v", "w"]].to_numpy()[k]))
        ep.append(np.linalg.norm(x0[model.POS][:2] - truth[["x_E", "y_E"]].to_numpy()[k]))
    sigma_v = np.sqrt(np.diag(FilterConfig().P0)[model.VEL])
    assert np.sqrt(np.mean(np.square(ev))) < np.sqrt(np.sum(sigma_v**2)), ev
    assert np.sqrt(np.mean(np.square(ep))) < 3.0, ep
