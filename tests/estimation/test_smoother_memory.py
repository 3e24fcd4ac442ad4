"""Memory of the smoother: a 1 h flight at 100 Hz (360 000 grid points) must fit in ~2 GB.

Measured, not estimated: tracemalloc (numpy reports its buffers to it) records the peak
traced memory of :func:`estimation.smoother.smooth` on two short flights; the slope
(peak_2 - peak_1) / (K_2 - K_1) is the marginal cost of one grid point, all arrays and
temporary lists included, without the fixed overhead (the default blocks add a fixed
~5 MB (two-filter fusion, 512 points) or ~20 MB (URTS forecasts, 256 steps)).  The flight has every slow sensor
(AHRS, TAS, baro) at every IMU sample and GPS at 5 Hz, the worst case for the stored
innovations per grid point.
"""

import gc
import tracemalloc

import pytest

from estimation import smoother
from tests.support.smoother_flight import make_flights

STEPS_1H_100HZ = 3600 * 100
BUDGET = 2.0e9  # bytes


def _peak_and_result(f, **kw):
    streams = f.streams()
    gc.collect()  # garbage of earlier tests must not be freed (or allocated) inside the traced window
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        res = smoother.smooth("ukf", f.t, f.u, streams, f.x0, f.P0, f.Q1, f.Q2, **kw)
        current, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak - base, current - base, res


@pytest.mark.parametrize("method", ["two_filter", "urts"])
def test_smoother_memory_per_grid_point_fits_a_1h_100hz_flight_in_2gb(method):
    f1, f2 = (make_flights([1], d, slow_rate=50.0)[0] for d in (1.0, 3.0))
    # block=16 < K: the fusion / forecast block buffers are then a fixed cost, out of the slope;
    # a first untraced-for-the-result run compiles the numba kernels (their memory is not per point)
    _peak_and_result(f1, method=method, block=16)
    p1, c1, r1 = _peak_and_result(f1, method=method, block=16)
    p2, c2, r2 = _peak_and_result(f2, method=method, block=16)
    dK = r2.time.size - r1.time.size
    peak_per_point = (p2 - p1) / dK
    kept_per_point = (c2 - c1) / dK
    arrays_per_point = (r2.nbytes() - r1.nbytes()) / dK
    gb = peak_per_point * STEPS_1H_100HZ / 1e9
    print(f"{method}: peak {peak_per_point:.0f} B, kept {kept_per_point:.0f} B, result arrays "
          f"{arrays_per_point:.0f} B per grid point -> 1 h at 100 Hz: peak {gb:.2f} GB")
    assert peak_per_point * STEPS_1H_100HZ < BUDGET
    # the result's own arrays are what stays: within 10 % of the traced memory kept
    assert abs(kept_per_point - arrays_per_point) < 0.1 * kept_per_point
    # and the full 16x16 covariance is stored once (smoothed), not per run
    assert arrays_per_point < 2 * 16 * 16 * 8
