"""Guards of the AUKF-CS, eq. (13)-(14) (estimation/adaptive.py and run_aukf)."""

import numpy as np
import pytest
from scipy.stats import f as f_dist

from estimation import adaptive
from estimation import measurements as ms
from estimation.filters import run_aukf, run_ukf
from tests.support.est_flight import SIG_GPS, filter_setup, make_flight

JUMP_T, JUMP = 12.0, np.array([30.0, -20.0])  # a 36 m GPS jump (multipath / jamming onset)


@pytest.fixture(scope="module")
def jump_case():
    f = make_flight(16.0, seed=3)
    x0, P0, Q1, Q2 = filter_setup(f, seed=4)
    gps = f.gps + np.where(f.t_gps[:, None] >= JUMP_T, JUMP, 0.0)
    streams = f.streams(gps=False) + [ms.gps_stream(f.t_gps, gps, SIG_GPS)]
    aukf = run_aukf(f.t_u, f.u, streams, x0, P0, Q1, Q2)
    return f, aukf, run_ukf(f.t_u, f.u, streams, x0, P0, Q1, Q2), streams


def test_scale_factor_is_eq_13():
    prev = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    assert adaptive.scale_factor(np.array([3.0, 0.0]), prev) == pytest.approx(9.0 / ((1 + 4 + 2) / 3))
    assert adaptive.scaled_covariance(np.eye(2), 0.3)[0, 0] == 1.0  # eq. (14): never shrinks R
    w = adaptive.ScaleWindow(2)
    assert w.s_k(np.array([1.0, 0])) == 1.0 and w.s_k(np.array([2.0, 0])) == 1.0  # < N previous: no scaling
    assert w.s_k(np.array([3.0, 0])) == pytest.approx(9.0 / 2.5)


def test_s_k_rises_above_one_at_a_gps_jump(jump_case):
    f, res, _, streams = jump_case
    k = int(np.searchsorted(res.s_k_time, JUMP_T))
    assert len(res.s_k) == len(f.t_gps)
    # without a jump nu_k^T nu_k / mean(previous) ~ F(2, 2N); the jump must exceed its 99.9 % quantile
    assert res.s_k[k] > f_dist.ppf(0.999, 2, 2 * 10)
    assert np.all(res.s_k[:10] == 1.0)  # eq. (13) needs N = 10 previous innovations


def test_only_the_gps_block_of_r_is_scaled_at_gps_epochs(jump_case):
    f, res, _, streams = jump_case
    gps = res.innovations["gps"]
    np.testing.assert_allclose(gps.R[:, 0, 0], np.maximum(res.s_k, 1.0) * SIG_GPS**2)
    for s in streams:
        if s.name != "gps":  # every other sensor keeps its own R
            rec = res.innovations[s.name]
            np.testing.assert_array_equal(rec.R, s.R[rec.index])


def test_aukf_is_pulled_less_by_the_jump_than_the_ukf(jump_case):
    f, aukf, ukf, _ = jump_case
    k = int(np.searchsorted(f.t_gps, JUMP_T))
    row = aukf.innovations["gps"].row[k]  # first GPS epoch after the jump, same grid in both runs
    truth = f.truth_fn(aukf.time[row : row + 1])[0, 7:9]
    assert np.linalg.norm(aukf.x[row, 7:9] - truth) < np.linalg.norm(ukf.x[row, 7:9] - truth)
