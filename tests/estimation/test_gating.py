"""Innovation gating (estimation/gating.py): outliers of any size leave the estimate where it was."""

import numpy as np
import pytest
from scipy.stats import norm

from estimation import fastukf, gating
from estimation import measurements as ms
from estimation.filters import FilterConfig, run_filter
from estimation.smoother import smooth
from tests.support.est_flight import SIG_GPS, filter_setup, make_flight

GATED = FilterConfig(gate_sigma=5.0)


def test_gate_threshold_is_n_sigma_in_one_dimension_and_same_tail_in_more():
    assert gating.gate_threshold(5.0, 1) == pytest.approx(25.0, rel=1e-9)
    # 2 dof: chi2 survival exp(-d2 / 2) equals the two-sided 5-sigma tail
    d2 = gating.gate_threshold(5.0, 2)
    assert np.exp(-d2 / 2.0) == pytest.approx(2.0 * norm.sf(5.0), rel=1e-9)


def test_quaternion_block_is_tested_with_three_degrees_of_freedom():
    S = np.eye(4)
    nu = np.zeros(4)
    nu[1] = np.sqrt(gating.gate_threshold(5.0, 3)) * 0.999  # just inside the 3-dof gate
    keep = gating.accepted_samples(nu, S, [slice(0, 4)], [slice(0, 4)], 5.0)
    assert keep.all()
    nu[1] *= 1.002 / 0.999
    assert not gating.accepted_samples(nu, S, [slice(0, 4)], [slice(0, 4)], 5.0).any()


@pytest.fixture(scope="module")
def outlier_flight():
    f = make_flight(8.0, seed=3)
    x0, P0, Q1, Q2 = filter_setup(f, seed=4)
    clean = f.streams()
    k = int(np.searchsorted(f.t_gps, 5.0))
    gps = f.gps.copy()
    gps[k] += [1400.0, -1430.0]  # a 2 km outlier
    bad = f.streams(gps=False) + [ms.gps_stream(f.t_gps, gps, SIG_GPS)]
    return f, (x0, P0, Q1, Q2), clean, bad, k


def _pos(res):
    return res.x[:, 7:9]


@pytest.mark.parametrize("variant", ["ukf", "aukf", "imm"])
def test_a_2km_gps_outlier_moves_the_gated_estimate_less_than_1m(outlier_flight, variant):
    f, (x0, P0, Q1, Q2), clean, bad, k = outlier_flight
    ref = run_filter(f.t_u, f.u, clean, x0, P0, Q1, Q2, variant=variant, config=GATED)
    out = run_filter(f.t_u, f.u, bad, x0, P0, Q1, Q2, variant=variant, config=GATED)
    moved = np.max(np.linalg.norm(_pos(out) - _pos(ref), axis=1))
    assert moved < 1.0, f"{variant}: the gated estimate moved {moved:.2f} m"
    assert out.rejected["gps"] >= 1
    assert not out.innovations["gps"].accepted[k]
    # without the gate (the paper's filters) the same outlier drags the UKF and the IMM; the AUKF-CS
    # scales it down by s_k but still moves
    paper = run_filter(f.t_u, f.u, bad, x0, P0, Q1, Q2, variant=variant)
    paper_moved = np.max(np.linalg.norm(_pos(paper) - _pos(ref), axis=1))
    assert paper_moved > {"ukf": 5.0, "aukf": 0.1, "imm": 1.0}[variant]
    assert paper.rejected["gps"] == 0


@pytest.mark.parametrize("variant", ["ukf", "imm"])
def test_a_2km_outlier_moves_the_gated_smoother_less_than_1m(outlier_flight, variant):
    f, (x0, P0, Q1, Q2), clean, bad, k = outlier_flight
    ref = smooth(variant, f.t_u, f.u, clean, x0, P0, Q1, Q2, config=GATED)
    out = smooth(variant, f.t_u, f.u, bad, x0, P0, Q1, Q2, config=GATED)
    assert np.max(np.linalg.norm(out.x[:, 7:9] - ref.x[:, 7:9], axis=1)) < 1.0
    assert out.backward.innovations["gps"].n_rejected >= 1  # the backward filter gates it too


def test_gate_keeps_a_consistent_sensor_almost_always(outlier_flight):
    f, (x0, P0, Q1, Q2), clean, _, _ = outlier_flight
    res = run_filter(f.t_u, f.u, clean, x0, P0, Q1, Q2, config=GATED)
    n = sum(len(r.time) for r in res.innovations.values())
    assert sum(res.rejected.values()) <= 0.01 * n  # 5 sigma: ~6e-7 per sample if the filter is consistent


@pytest.mark.skipif(not fastukf.available(), reason="numba not installed")
@pytest.mark.parametrize("variant", ["ukf", "aukf", "imm"])
@pytest.mark.parametrize("backward", [False, True])
def test_gated_numba_backend_equals_numpy_backend(outlier_flight, variant, backward):
    f, (x0, P0, Q1, Q2), _, bad, _ = outlier_flight
    start = f.truth[-1] if backward else x0
    runs = [
        run_filter(f.t_u, f.u, bad, start, P0, Q1, Q2, variant=variant, backward=backward,
                   config=FilterConfig(backend=b, gate_sigma=5.0, imm_evidence="all"))
        for b in ("numpy", "numba")
    ]
    np.testing.assert_allclose(runs[0].x, runs[1].x, atol=1e-9, rtol=0)
    np.testing.assert_allclose(runs[0].P, runs[1].P, atol=1e-9, rtol=0)
    assert runs[0].rejected == runs[1].rejected and runs[0].rejected["gps"] >= 1
    for name in runs[0].innovations:
        np.testing.assert_array_equal(runs[0].innovations[name].accepted, runs[1].innovations[name].accepted)
    if variant == "imm":
        np.testing.assert_allclose(runs[0].model_prob, runs[1].model_prob, atol=1e-9)


def test_an_exempt_stream_is_never_gated():
    S = np.eye(2)
    nu = np.array([100.0, 0.0])
    sl = [slice(0, 2)]
    assert not gating.accepted_samples(nu, S, sl, [], 5.0, ["camera"], ())[0]
    assert gating.accepted_samples(nu, S, sl, [], 5.0, ["camera"], ("camera",))[0]


@pytest.mark.parametrize("variant", ["aukf", "imm"])
def test_a_rejected_outlier_is_exactly_a_missing_fix_for_filter_and_smoother(outlier_flight, variant):
    """What a 2 km outlier "moves" against the clean run is the loss of one good fix (bench_faults'
    moved_vs_drop): against the same data with that fix missing, nothing (AUKF-CS window, IMM
    evidence and mixing, backward filter and fusion included)."""
    f, (x0, P0, Q1, Q2), _, bad, k = outlier_flight
    m = np.arange(len(f.t_gps)) != k
    dropped = f.streams(gps=False) + [ms.gps_stream(f.t_gps[m], f.gps[m], SIG_GPS)]
    cfg = FilterConfig(gate_sigma=5.0, imm_evidence="all", backward_imm_prior="forward")
    a = smooth(variant, f.t_u, f.u, bad, x0, P0, Q1, Q2, config=cfg)
    b = smooth(variant, f.t_u, f.u, dropped, x0, P0, Q1, Q2, config=cfg)
    # the outlier's stamp is one more grid row: compare at the input stamps.  1 cm: the IMM still runs
    # its cycle at the rejected epoch (one Markov step of Pi, no evidence), which moves its mixture by
    # ~0.3 mm here; 2 km of outlier through any leak would be metres
    for xa, xb in ((a.forward.x, b.forward.x), (a.x, b.x)):
        assert np.max(np.abs(xa[a.at_input, 7:9] - xb[b.at_input, 7:9])) < 0.01
