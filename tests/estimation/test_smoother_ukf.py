"""The nonlinear smoothers (two-filter eq. 15-18, unscented RTS) on model-consistent flights.

Statistics: the truth of tests/smoother_flight.py obeys the filter's own discrete model,
so a consistent smoother's horizontal-position NEES is chi^2_2 per sample.  Successive
samples are strongly correlated (the smoothed error decorrelates over ~1.5-2 s: GPS 5 Hz,
camera fixes 1 Hz, the dynamics in between), so the coverage and NEES tests thin the
samples to one per THIN grid points and check that the measured autocorrelation at that
lag is small before treating them as independent.
"""

import numpy as np
import pytest
from scipy.stats import binom, chi2, norm

from estimation import filters, model, smoother
from estimation.attitude import error_chart
from estimation.attitude import error_covariance as attitude_error_covariance
from estimation.two_filter import two_filter_combine
from estimation.urts import forecast_with_cross, forecast_with_cross_batch
from tests.support.smoother_flight import make_flights

DURATION, N_FLIGHTS = 20.0, 3
CAMERA_DT, CAMERA_SIGMA = 1.0, 0.2
THIN = 100  # grid points = 2 s at 50 Hz, the decorrelation time of the smoothed error
PHASE = 25  # first thinned sample at 0.5 s: halfway between camera fixes, not on them
ELLIPSE = chi2.ppf(0.99, 2)


def _args(f):
    return f.t, f.u, f.streams(), f.x0, f.P0, f.Q1, f.Q2


@pytest.fixture(scope="module")
def races():
    flights = make_flights(range(100, 100 + N_FLIGHTS), DURATION, camera_times=np.arange(1.0, DURATION, CAMERA_DT),
                           camera_sigma=CAMERA_SIGMA)
    out = []
    for f in flights:
        args = _args(f)
        fwd = filters.run_filter(*args)
        out.append(dict(
            flight=f,
            fwd=fwd,
            tf=smoother.smooth("ukf", *args, forward=fwd),
            lit=smoother.smooth("ukf", *args, forward=fwd, literal_paper=True),
            urts=smoother.smooth("ukf", *args, forward=fwd, method="urts"),
            camera_rows=np.searchsorted(fwd.time, f.sensors["camera"][0]),
        ))
    return out


def _horizontal_nees(x_true, r):
    e = x_true[:, 7:9] - r.x[:, 7:9]
    return np.einsum("ki,ki->k", e, np.linalg.solve(r.P[:, 7:9, 7:9], e[..., None])[..., 0])


# ---- plumbing: the smoother's own loops equal estimation.filters ----------------------------------


def test_forecast_with_cross_equals_ukf_forecast_and_its_cross_covariance_is_P_F_transpose():
    from estimation.ukf import forecast

    f = make_flights([7], 0.2)[0]
    x, u0, u1 = f.x_true[0], f.u[0], f.u[1]
    xp, Pp = forecast(x, f.P0, u0, u1, 0.02, f.Q1, f.Q2)
    xc, Pc, C = forecast_with_cross(x, f.P0, u0, u1, 0.02, f.Q1, f.Q2)
    np.testing.assert_allclose(xc, xp, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Pc, Pp, rtol=0, atol=1e-12)
    # the batched version (the RTS pass) equals it step by step, any sign of dt, any noise scale
    B = 6
    xb, Pb = f.x_true[:B], np.stack([f.P0 * (1 + 0.2 * i) for i in range(B)])
    dtb, s1, s2 = 0.02 * np.where(np.arange(B) % 2, 1.0, -1.0), np.linspace(1, 3, B), np.linspace(0.5, 1, B)
    batch = forecast_with_cross_batch(xb, Pb, f.u[:B], f.u[1 : B + 1], dtb, s1, s2, f.Q1, f.Q2)
    for i in range(B):
        one = forecast_with_cross(xb[i], Pb[i], f.u[i], f.u[i + 1], dtb[i], s1[i] * f.Q1, s2[i] * f.Q2)
        for a, b in zip(batch, one, strict=True):
            np.testing.assert_allclose(a[i], b, rtol=0, atol=1e-12)
    # for a tiny covariance the unscented cross-covariance is P F^T, F the Jacobian of the step
    P = 1e-10 * np.eye(16)
    _, _, C = forecast_with_cross(x, P, u0, u1, 0.02, None, None, normalize=False)
    F = np.column_stack([(model.rk4_step(x + 1e-6 * e, u0, u1, 0.02) - model.rk4_step(x - 1e-6 * e, u0, u1, 0.02))
                         / 2e-6 for e in np.eye(16)])
    np.testing.assert_allclose(C, P @ F.T, rtol=0, atol=1e-6 * np.abs(P @ F.T).max())


@pytest.mark.parametrize("variant", ["ukf", "aukf", "imm"])
def test_backward_pass_and_fusion_equal_run_filter_backward_with_predicted(variant):
    # the smoother steps its own copy of run_filter's grid to fuse on the fly; it must be the
    # same backward filter, and fuse its *predicted* (default) or *filtered* (literal) estimate
    f = make_flights([3], 3.0, camera_times=[1.01], camera_sigma=0.5)[0]
    f.sensors["gps"][1][3] = np.nan  # a bad sample: skipped by both
    f.sensors["gps"] = (f.sensors["gps"][0] + 0.007, f.sensors["gps"][1])  # stamps between IMU ticks
    args = _args(f)
    fwd = filters.run_filter(*args, variant=variant)
    assert fwd.n_skipped == 1 and fwd.time.size > f.t.size  # the grid has the GPS stamps
    sm = smoother.smooth(variant, *args, forward=fwd)
    lit = smoother.smooth(variant, *args, forward=fwd, literal_paper=True)
    xb0, Pb0 = sm.backward_prior
    back = filters.run_filter(f.t, f.u, args[2], xb0, Pb0, f.Q1, f.Q2, variant=variant, backward=True,
                              store_predicted=True)
    np.testing.assert_array_equal(sm.backward.x, back.x)
    np.testing.assert_array_equal(sm.backward.P_pos, back.P[:, 7:10, 7:10])
    for res, (xb, Pb) in ((sm, (back.x_pred, back.P_pred)), (lit, (back.x, back.P))):
        x_s, P_s = two_filter_combine(fwd.x, fwd.P, xb, Pb, quat=model.QUAT)
        np.testing.assert_allclose(res.x, x_s, rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.P, P_s, rtol=0, atol=1e-12)
    # full-state PSD ordering against the backward filter too (15-dof charts): P_s <= P_b
    Pe_s = attitude_error_covariance(sm.x, sm.P, model.QUAT)
    for Pb, xb in ((back.P, back.x), (back.P_pred, back.x_pred)):
        Pe_b = attitude_error_covariance(xb, Pb, model.QUAT)
        gap = np.linalg.eigvalsh(Pe_b - Pe_s).min(axis=1) / np.linalg.eigvalsh(Pe_b).max(axis=1)
        assert gap.min() > -1e-8
    # the forward result handed in is untouched, and the returned forward signals are its own
    assert np.array_equal(sm.forward.P_pos, fwd.P[:, 7:10, 7:10])
    # the smoother's own forward pass (keeps less) is the same forward filter
    own = smoother.smooth(variant, *args)
    np.testing.assert_array_equal(own.forward.x, fwd.x)
    np.testing.assert_array_equal(own.forward.P_pos, fwd.P[:, 7:10, 7:10])
    np.testing.assert_array_equal(own.at_measurement, fwd.at_measurement)
    assert own.forward.n_skipped == own.backward.n_skipped == 1
    for name, rec in fwd.innovations.items():
        for key in ("time", "index", "row", "nu", "S", "R"):
            np.testing.assert_array_equal(getattr(own.forward.innovations[name], key), getattr(rec, key))
    np.testing.assert_allclose(own.x, sm.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(own.P, sm.P, rtol=0, atol=1e-12)
    if variant == "aukf":
        np.testing.assert_array_equal(own.forward.s_k, fwd.s_k)
    if variant == "imm":
        assert sm.model_prob.shape == (fwd.time.size, 2)
        np.testing.assert_allclose(sm.model_prob.sum(axis=1), 1.0)


# ---- statistics on simulated flights -----------------------------------------------------------


def test_smoothed_position_error_is_below_the_forward_filters_on_average(races):
    for method in ("tf", "urts"):
        err = {k: [] for k in ("fwd", "bwd", method)}
        for r in races:
            xt = r["flight"].x_true[:, 7:10]
            err["fwd"].append(np.linalg.norm(r["fwd"].x[:, 7:10] - xt, axis=1).mean())
            err["bwd"].append(np.linalg.norm(r["tf"].backward.x[:, 7:10] - xt, axis=1).mean())
            err[method].append(np.linalg.norm(r[method].x[:, 7:10] - xt, axis=1).mean())
        # on every flight, and on average, below both the forward and the backward filter
        assert all(s < f for s, f in zip(err[method], err["fwd"], strict=True)), err
        assert all(s < b for s, b in zip(err[method], err["bwd"], strict=True)), err


def test_smoothed_covariance_is_no_larger_than_either_filters_in_psd_sense(races):
    for r in races:
        fwd, tf, urts = r["fwd"], r["tf"], r["urts"]
        Pe_f = attitude_error_covariance(fwd.x, fwd.P, model.QUAT)  # 15-dof charts (quaternion norm removed)
        for sm in (tf, urts):
            Pe_s = attitude_error_covariance(sm.x, sm.P, model.QUAT)
            gap = np.linalg.eigvalsh(Pe_f - Pe_s).min(axis=1) / np.linalg.eigvalsh(Pe_f).max(axis=1)
            assert gap.min() > -1e-8  # round-off of a 16x16 float64 chain, relative to the largest variance
        gap_b = np.linalg.eigvalsh(tf.backward.P_pos - tf.P[:, 7:10, 7:10]).min(axis=1)
        assert gap_b.min() > -1e-10


def test_smoothed_099_ellipses_contain_the_truth_at_a_rate_consistent_with_099(races):
    # thinned to one sample per decorrelation time, the misses are Binomial(n, 0.01); accept
    # unless the count is outside the two-sided 99.8 % interval of that binomial
    for method in ("tf", "urts"):
        misses, n, corr = 0, 0, []
        for r in races:
            d = _horizontal_nees(r["flight"].x_true, r[method])
            z = (r["flight"].x_true[:, 7] - r[method].x[:, 7]) / np.sqrt(r[method].P[:, 7, 7])
            corr.append(np.corrcoef(z[:-THIN], z[THIN:])[0, 1])
            thinned = d[PHASE::THIN]
            misses += int(np.sum(thinned > ELLIPSE))
            n += thinned.size
        assert abs(np.mean(corr)) < 0.25, corr  # the samples are effectively independent at this lag
        lo, hi = binom.ppf(0.001, n, 0.01), binom.isf(0.001, n, 0.01)
        assert lo <= misses <= hi, (method, misses, n)


def test_smoothed_nees_of_thinned_samples_is_inside_its_chi2_band(races):
    # sum of n independent chi^2_2 is chi^2_2n: two-sided 99.8 % band of the mean NEES
    for method in ("tf", "urts"):
        d = np.concatenate([_horizontal_nees(r["flight"].x_true, r[method])[PHASE::THIN] for r in races])
        lo, hi = chi2.ppf([0.001, 0.999], 2 * d.size) / d.size
        assert lo < d.mean() < hi, (method, d.mean(), lo, hi)


def test_smoothed_attitude_nees_of_thinned_samples_is_inside_its_chi2_band(races):
    # guards the 3-dof quaternion fusion: the attitude error (rotation vector, attitude.error_chart)
    # against the attitude block of the rank-15 smoothed covariance, chi^2_3 per thinned sample
    for method in ("tf", "urts"):
        d = []
        for r in races:
            e, C = error_chart(r["flight"].x_true, r[method].x, r[method].P, model.QUAT)
            ea, Ca = e[:, 3:6], C[:, 3:6, 3:6]
            d.append(np.einsum("ki,ki->k", ea, np.linalg.solve(Ca, ea[..., None])[..., 0])[PHASE::THIN])
        d = np.concatenate(d)
        lo, hi = chi2.ppf([0.001, 0.999], 3 * d.size) / d.size
        assert lo < d.mean() < hi, (method, d.mean(), lo, hi)


def test_literal_paper_combination_is_overconfident_at_the_camera_fixes(races):
    # forward filtered + backward filtered counts each fix twice: at a fix its covariance is
    # smaller (and its mean pulled towards the fix, which it trusts twice).  For a fix carrying
    # information I_k against I_o from everything else its expected NEES is (I_o + 4 I_k) /
    # (I_o + 2 I_k) times the correct one's (up to 2).  Shown as: the correct smoother's NEES
    # at the fixes is inside its chi^2 band (fixes 1 s apart: independent samples), and the
    # literal one's is higher, significantly so in a paired comparison (one-sided p < 0.001).
    nc, nl, gap = [], [], []
    for r in races:
        rows = r["camera_rows"]
        nc.append(_horizontal_nees(r["flight"].x_true, r["tf"])[rows])
        nl.append(_horizontal_nees(r["flight"].x_true, r["lit"])[rows])
        gap.append(np.linalg.eigvalsh(r["tf"].P[rows, 7:9, 7:9] - r["lit"].P[rows, 7:9, 7:9]).min(axis=1))
    nc, nl = np.concatenate(nc), np.concatenate(nl)
    lo, hi = chi2.ppf([0.001, 0.999], 2 * nc.size) / nc.size
    print(f"camera rows n={nc.size}: NEES correct {nc.mean():.2f}, literal {nl.mean():.2f}, band [{lo:.2f}, {hi:.2f}]")
    assert np.concatenate(gap).min() > 0.0  # literal covariance strictly smaller at every fix
    assert lo < nc.mean() < hi
    d = nl - nc
    assert d.mean() / (d.std(ddof=1) / np.sqrt(d.size)) > norm.isf(0.001)


def test_every_variant_smoother_improves_on_its_forward_filter():
    f = make_flights([21], 6.0, camera_times=np.arange(1.0, 6.0, 2.0), camera_sigma=0.5)[0]
    args = _args(f)
    xt = f.x_true[:, 7:10]
    for variant in ("aukf", "imm"):
        fwd = filters.run_filter(*args, variant=variant)
        for method in ("two_filter", "urts"):
            sm = smoother.smooth(variant, *args, method=method, forward=fwd)
            e_s = np.linalg.norm(sm.x[:, 7:10] - xt, axis=1).mean()
            e_f = np.linalg.norm(fwd.x[:, 7:10] - xt, axis=1).mean()
            assert e_s < e_f, (variant, method, e_s, e_f)


def test_default_backward_prior_is_effectively_uninformative():
    # widening the backward prior (x3 sigma on velocity and position, x10 bias variance) must
    # not move the smoothed estimate by more than 0.1 sigma (a 1 % change of the NEES, far
    # inside its chi^2 band) once the backward filter has seen 1 s of data; narrowing it to
    # an informative prior (1 m/s, 10 m, forward P0 biases) does move it near the final time
    f = make_flights([4], 6.0)[0]
    args = _args(f)
    fwd = filters.run_filter(*args)
    ref = smoother.smooth("ukf", *args, forward=fwd)
    cols = np.r_[0:3, 7:16]  # velocity, position, biases (attitude: AHRS-dominated, see docs)
    sd = np.sqrt(np.diagonal(ref.P, axis1=1, axis2=2))[:, cols]
    wide = smoother.smooth("ukf", *args, forward=fwd,
                           backward_prior=smoother.BackwardPrior(velocity=30.0, position=300.0, bias_inflation=1e3))
    tight = smoother.smooth("ukf", *args, forward=fwd,
                            backward_prior=smoother.BackwardPrior(velocity=1.0, position=10.0, bias_inflation=1.0))
    last = ref.time > ref.time[-1] - 1.0
    z_wide = np.abs(wide.x[:, cols] - ref.x[:, cols]) / sd
    z_tight = np.abs(tight.x[:, cols] - ref.x[:, cols]) / sd
    assert z_wide[~last].max() < 0.1, z_wide[~last].max(axis=0)
    assert z_tight[last].max() > 0.1  # the check is sensitive to an informative prior


def test_imm_smoother_flags_a_jammed_gps_window_and_beats_the_ukf_smoother_there():
    # Smoother 3 of the paper: GPS noise 20 m for 4 s while the filters assume 2 m; the IMM's
    # model 2 (GPS variances x100 = 20 m) should own the window, and the smoothed path should
    # be far better there than the UKF smoother's, which trusts the jammed fixes
    f = make_flights([8], 10.0, gps_jam=(3.0, 7.0, 20.0))[0]
    args = _args(f)
    win = (f.t >= 3.0) & (f.t < 7.0)
    err = {}
    for variant in ("ukf", "imm"):
        fwd = filters.run_filter(*args, variant=variant)
        sm = smoother.smooth(variant, *args, forward=fwd)
        err[variant] = np.linalg.norm(sm.x[win, 7:10] - f.x_true[win, 7:10], axis=1).mean()
        if variant == "imm":
            err["imm_forward"] = np.linalg.norm(fwd.x[win, 7:10] - f.x_true[win, 7:10], axis=1).mean()
            assert sm.model_prob[win, 1].mean() > 0.9 and sm.model_prob[~win, 1].mean() < 0.1
    assert err["imm"] < err["imm_forward"] and err["imm"] < 0.5 * err["ukf"], err


@pytest.mark.parametrize("method", ["two_filter", "urts"])
def test_consume_forward_writes_the_smoothed_covariance_over_the_forwards_and_changes_nothing_else(method):
    """The pipeline's smoother reuses the forward run's covariance buffer (2.6 kB per grid point at 18 states):
    same smoothed result as with a buffer of its own, and forward.P is that result's P."""
    f = make_flights([7], 4.0)[0]
    args = _args(f)
    fwd = filters.run_filter(*args)
    own = smoother.smooth("ukf", *args, forward=fwd, method=method)
    P_forward = fwd.P.copy()
    reused = smoother.smooth("ukf", *args, forward=fwd, method=method, consume_forward=True)
    assert reused.P is fwd.P and own.P is not fwd.P
    np.testing.assert_array_equal(reused.x, own.x)
    np.testing.assert_array_equal(reused.P, own.P)
    assert not np.allclose(P_forward, own.P)  # the forward's covariance really was overwritten
