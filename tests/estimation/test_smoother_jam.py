"""The smoother is never worse than its filter: a flight that ends inside a jammed GPS window (issue 13, item 4).

The backward filter starts at the last sample, inside the jam, with nothing to show it the offset:
it follows the jammed GPS with a ~1 m sigma, and when the good GPS returns (backward in time) its
model 1 rejects it.  Fusing that estimate with the forward one by eq. (17)-(18) put the smoother
halfway (45 m) between the truth and the jam; the fusion gate (estimation.two_filter.fusion_keep)
fuses only the blocks where the two filters are consistent.
"""

import numpy as np
import pytest

from estimation import measurements as ms
from estimation.filters import FilterConfig
from estimation.smoother import smooth
from tests.support.est_flight import SIG_GPS, filter_setup, make_flight

JAM = 100.0  # m, GPS offset over the last 5 s of a 12 s flight
ROBUST = FilterConfig(gate_sigma=5.0, imm_gps_scale=(250.0 / SIG_GPS) ** 2, imm_evidence="all",
                      backward_imm_prior="forward")  # the robust profile: 250 m jamming budget


@pytest.fixture(scope="module")
def jam_at_end():
    f = make_flight(12.0, seed=3)
    setup = filter_setup(f, seed=4)
    gps = f.gps.copy()
    gps[f.t_gps >= 7.0] += JAM / np.sqrt(2.0)
    return f, setup, f.streams(gps=False) + [ms.gps_stream(f.t_gps, gps, SIG_GPS)]


def test_imm_smoother_is_no_worse_than_its_filter_on_a_flight_ending_inside_a_jam(jam_at_end):
    f, (x0, P0, Q1, Q2), streams = jam_at_end
    res = smooth("imm", f.t_u, f.u, streams, x0, P0, Q1, Q2, config=ROBUST)
    true = f.truth_fn(res.time)[:, 7:9]
    rmse_f = np.sqrt(np.mean(np.sum((res.forward.x[:, 7:9] - true) ** 2, axis=1)))
    rmse_s = np.sqrt(np.mean(np.sum((res.x[:, 7:9] - true) ** 2, axis=1)))
    rmse_b = np.sqrt(np.mean(np.sum((res.backward.x[:, 7:9] - true) ** 2, axis=1)))
    assert rmse_b > 30.0  # the backward filter did lock onto the jam: the case is what it says
    assert rmse_s <= rmse_f, f"smoother {rmse_s:.2f} m, filter {rmse_f:.2f} m"
    pos_kept = res.fusion_keep[:, 2]
    assert not pos_kept[res.time < 6.0].any()  # the locked-on backward position is never fused
    assert res.fusion_keep[:, 0].mean() > 0.5  # ... its velocity mostly is (the offset does not bias it)


def test_ukf_smoother_goes_backward_without_the_gps_its_filter_refused_to_the_end(jam_at_end):
    """The UKF's backward pass does not see the fixes its forward refused to the end (smoother._without_gps_from):
    it never locks onto the jam (before: 30+ m off, its position never fused before 6 s), so every block is fused.
    Measured: before the jam the smoother is 0.75 m RMS, the filter 1.22 m; over the 5 s of the jam
    (no camera fixes here: the backward has no position information of its own there) it is 0.1-0.3 m worse than
    the dead-reckoning filter (1.96 against 1.91 m over the flight; with camera fixes in the trailing jam, the
    demo race, the smoother gains most there: docs/smoother.md)."""
    f, (x0, P0, Q1, Q2), streams = jam_at_end
    res = smooth("ukf", f.t_u, f.u, streams, x0, P0, Q1, Q2, config=ROBUST)
    true = f.truth_fn(res.time)[:, 7:9]
    err = {k: np.sqrt(np.sum((x[:, 7:9] - true) ** 2, axis=1))
           for k, x in (("f", res.forward.x), ("s", res.x), ("b", res.backward.x))}
    rms = {k: float(np.sqrt(np.mean(e**2))) for k, e in err.items()}
    before = {k: float(np.sqrt(np.mean(e[res.time < 7.0] ** 2))) for k, e in err.items()}
    assert rms["b"] < 5.0, rms  # the backward dead-reckoned the jam from its prior and met the good GPS
    assert res.fusion_keep.mean() > 0.99
    assert before["s"] < 0.7 * before["f"], before
    assert rms["s"] < 1.05 * rms["f"], rms


def test_the_fusion_gate_keeps_every_block_of_a_consistent_flight(jam_at_end):
    f, (x0, P0, Q1, Q2), _ = jam_at_end
    res = smooth("imm", f.t_u, f.u, f.streams(), x0, P0, Q1, Q2, config=ROBUST)
    assert res.fusion_keep.mean() > 0.99  # 5 sigma per block: a false rejection is a ~1e-6 event per row
