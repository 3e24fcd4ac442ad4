"""The compiled time loop (estimation/fastpass_kernels.py, estimation/row_pack.py) against the Python rows.

The compiled backend steps runs of rows in one numba call and leaves the adaptive stream's epochs and numerical
fallbacks to Python.  Stepping every row in Python on the same backend (``python_row`` all True) must give the
same numbers; so must the numpy backend.  The flight exercises what the kernels decide: samples the gate rejects
(a TAS outlier, a GPS ramp), the IMM's evidence of every accepted sample and its GPS offset states, the
smoothers' backward passes (fusion sink in chunks) and a sample whose R makes P_yy indefinite (fallback rows).
"""

import dataclasses

import numpy as np
import pytest

from estimation import engines, fastukf, grid
from estimation import measurements as ms
from estimation.fastpass_kernels import row_vector
from estimation.filters import FilterConfig, build_grid, run_filter
from estimation.smoother import smooth
from tests.support.est_flight import filter_setup, make_flight, with_velocity_error, with_wind_states

pytestmark = pytest.mark.skipif(not fastukf.available(), reason="numba not installed")

ROBUST = FilterConfig(gate_sigma=5.0, gate_exempt=("camera",), imm_evidence="all", backward_imm_prior="forward",
                      gps_window=1.0, gps_offset=(30.0, 60.0), imm_gps_scale=100.0)
VERR = (0.8, 3.0)  # the velocity-error states' (sigma, tau) of the 21-state runs (the specs' at 80 m/s)


@pytest.fixture(scope="module", params=[18, 21], ids=["18 states", "21 states"])
def robust_flight(request):
    """The robust profile's 18 states, and its 21 with the velocity-error states (ROBUST gets their config from
    :func:`_config`)."""
    f = make_flight(3.0, seed=21, wind=(3.0, -4.0))
    gps = f.gps.copy()
    gps[f.t_gps > 2.0] += np.outer(f.t_gps[f.t_gps > 2.0] - 2.0, [12.0, 4.0])  # a drag-off ramp
    tas = f.tas.copy()
    tas[[40, 41, 120]] += 40.0  # outliers the gate rejects inside the compiled rows
    fix = ms.camera_stream([1.5071, 2.6], f.truth_fn(np.array([1.5071, 2.6]))[:, 7:9] + 1.0, np.eye(2))
    streams = [ms.ahrs_stream(f.t_u, f.euler, np.radians(0.5)), ms.tas_stream(f.t_u, tas, 0.5, wind_sigma=0.0),
               ms.baro_stream(f.t_u, f.baro, 1.0), ms.gps_stream(f.t_gps, gps, 2.0), fix]
    x0, P0, Q1, Q2 = filter_setup(f, seed=22)
    x0, P0, Q2 = with_wind_states(x0, P0, Q2, wind_sigma=6.0, wind_walk_var=1e-4)
    if request.param == 21:
        x0, P0, Q2 = with_velocity_error(x0, P0, Q2, VERR[0])
    return f, streams, x0, P0, Q1, Q2


def _verr(Q2):
    return VERR if Q2.shape[0] == 21 else None


def _config(Q2, **kw):
    """ROBUST with Q2 and, on 21 states, the velocity-error states."""
    return dataclasses.replace(ROBUST, Q2=Q2, velocity_error=_verr(Q2), **kw)


def _all_rows_in_python(monkeypatch):
    real = grid.TimeGrid.row_pack

    def every_row(self, *a, **kw):
        pack = real(self, *a, **kw)
        return dataclasses.replace(pack, python_row=np.ones_like(pack.python_row))

    monkeypatch.setattr(grid.TimeGrid, "row_pack", every_row)


def _assert_equal(a, b, atol=1e-9):
    np.testing.assert_allclose(a.x, b.x, atol=atol, rtol=0)
    np.testing.assert_allclose(a.P, b.P, atol=atol, rtol=0)


@pytest.mark.parametrize("variant", ["ukf", "aukf", "imm"])
def test_compiled_rows_equal_python_rows_and_numpy_in_filters_and_smoothers(robust_flight, variant, monkeypatch):
    f, streams, x0, P0, Q1, Q2 = robust_flight
    cfg = _config(Q2)

    def runs(backend):
        c = dataclasses.replace(cfg, backend=backend)
        return (run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, variant=variant, config=c, store_predicted=True),
                smooth(variant, f.t_u, f.u, streams, x0, P0, Q1, Q2, config=c))

    compiled = runs("numba")
    numpy_runs = runs("numpy")
    with monkeypatch.context() as m:
        _all_rows_in_python(m)
        python_rows = runs("numba")
    filt = compiled[0]
    assert filt.rejected["tas"] >= 2  # the gate decided inside the compiled rows
    for other in (python_rows, numpy_runs):
        _assert_equal(filt, other[0])
        np.testing.assert_allclose(filt.x_pred, other[0].x_pred, atol=1e-9, rtol=0)
        np.testing.assert_allclose(filt.P_pred, other[0].P_pred, atol=1e-9, rtol=0)
        _assert_equal(compiled[1], other[1])
        np.testing.assert_allclose(compiled[1].backward.x, other[1].backward.x, atol=1e-9, rtol=0)
        for name, rec in filt.innovations.items():
            o = other[0].innovations[name]
            np.testing.assert_array_equal(rec.accepted, o.accepted)
            np.testing.assert_array_equal(rec.row, o.row)
            np.testing.assert_allclose(rec.nu, o.nu, atol=1e-9, rtol=0)
            np.testing.assert_allclose(rec.S, o.S, atol=1e-9, rtol=1e-12)
            np.testing.assert_allclose(rec.R, o.R, atol=1e-9, rtol=1e-12)
        if variant == "imm":
            np.testing.assert_allclose(filt.model_prob, other[0].model_prob, atol=1e-9)
            np.testing.assert_allclose(compiled[1].model_prob, other[1].model_prob, atol=1e-9)


@pytest.mark.parametrize("gate", [None, 5.0])
def test_a_covariance_without_cholesky_factor_is_left_to_the_python_rows(robust_flight, gate, monkeypatch):
    """An indefinite P0: the kernel cannot factor it for the TAS sigma points, hands row 0 to Python, where the
    clipped square root (estimation.linalg.robust_sqrt) runs, as on the numpy backend."""
    f, streams, x0, P0, Q1, Q2 = robust_flight
    P0 = P0.copy()
    P0[0, 0] = -1e-12
    python_times = []
    real = engines._UKFEngine.assimilate
    monkeypatch.setattr(engines._UKFEngine, "assimilate", lambda self, t, b: python_times.append(t) or real(self, t, b))
    runs = [run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, config=FilterConfig(backend=b, Q2=Q2, gate_sigma=gate,
                                                                         velocity_error=_verr(Q2)))
            for b in ("numpy", "numba")]
    n_numpy = sum(1 for _ in runs[0].time[runs[0].at_measurement])
    assert len(python_times) > n_numpy  # the numba run stepped some rows in Python ...
    assert python_times[n_numpy] == 0.0 and 0.0 not in streams[3].times  # ... row 0, which has no GPS
    assert len(python_times) - n_numpy < 0.2 * n_numpy  # and most rows compiled
    _assert_equal(runs[0], runs[1])
    np.testing.assert_allclose(runs[0].innovations["tas"].nu, runs[1].innovations["tas"].nu, atol=1e-9)


def test_an_indefinite_innovation_covariance_is_rejected_by_the_gate_in_the_compiled_rows(robust_flight):
    """A TAS sample with R = -1e4 (finite, so not skipped): its S has no Cholesky factor, d^2 = inf, rejected."""
    f, streams, x0, P0, Q1, Q2 = robust_flight
    tas = streams[1]
    R = tas.R.copy()
    R[60] = -1e4
    streams = [streams[0], dataclasses.replace(tas, R=R), *streams[2:]]
    runs = [run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, config=FilterConfig(backend=b, Q2=Q2, gate_sigma=5.0,
                                                                         velocity_error=_verr(Q2)))
            for b in ("numpy", "numba")]
    _assert_equal(runs[0], runs[1])
    assert not runs[1].innovations["tas"].accepted[60] and runs[1].innovations["tas"].accepted[59]


def test_the_row_pack_holds_each_rows_measurement_vector(robust_flight):
    f, streams, *_ = robust_flight
    values = streams[2].values.copy()
    values[[5, 77]] = np.nan  # skipped samples: counted, left out of their rows
    streams = [*streams[:2], dataclasses.replace(streams[2], values=values), *streams[3:]]
    g = build_grid(f.t_u, f.u, streams, ROBUST)
    pack = g.row_pack(streams, "gps", 5.0, ("camera",))
    assert g.row_pack(streams, "gps", 5.0, ("camera",)) is pack  # one pack per grid, streams and gate
    assert pack.skipped == {"ahrs": 0, "tas": 0, "baro": 2, "gps": 0, "camera": 0}
    for r in range(g.time.shape[0]):
        vec = g.measurement(r, streams, dict.fromkeys(pack.skipped, 0))
        y, R, sel, sgn, codes, qs, prm, off = row_vector.py_func(
            r, pack.row_start, pack.dim, pack.flat, pack.code, pack.quat, pack.thr, pack.R, pack.roff, pack.params,
            pack.pidx, pack.y, pack.sel, pack.sgn)
        if vec is None:
            assert y.size == 0
            continue
        rows = fastukf.plan(vec.models, vec.names)
        np.testing.assert_array_equal(y, vec.y)
        np.testing.assert_array_equal(R, vec.R)
        np.testing.assert_array_equal(sel, rows.sel)
        np.testing.assert_array_equal(sgn, rows.sgn)
        np.testing.assert_array_equal(codes, rows.codes)
        np.testing.assert_array_equal(qs, rows.quat)
        np.testing.assert_array_equal(off, [s.start for s in vec.slices])
        assert pack.python_row[r] == (vec.adaptive_slice is not None)


def test_the_compiled_finiteness_test_sees_nan_and_inf_despite_fastmath():
    """The kernels are compiled with fastmath, under which LLVM may fold np.isfinite to True: the old test
    never fired (a NaN state went on into the outputs).  It now reads the exponent bits."""
    from estimation.fastpass_kernels import _finite

    eye = np.eye(3)
    assert _finite(np.ones(3), eye)
    assert not _finite(np.array([1.0, np.nan, 0.0]), eye)
    assert not _finite(np.ones(3), np.where(eye > 0, np.inf, 0.0))
    assert not _finite(np.ones(3), np.where(eye > 0, -np.inf, 0.0))
