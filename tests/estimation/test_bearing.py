"""The pylon bearing measurement (estimation/bearing.py): model, both backends, value, gate."""

import numpy as np
import pytest

from estimation import bearing, fastukf, model
from estimation import measurements as ms
from estimation.filters import FilterConfig, run_filter
from tests.support.bearing_flight import bearing_samples
from tests.support.est_flight import filter_setup, make_flight
from vision.camera import Camera, mount_rotation


def _chart(points_cam, rays):
    """Gnomonic coordinates of camera-frame points about measured rays, written out independently."""
    out = []
    for p, r in zip(points_cam, rays, strict=True):
        b0 = r / np.linalg.norm(r)
        b1 = np.cross(np.eye(3)[np.argmin(np.abs(b0))], b0)
        b1 /= np.linalg.norm(b1)
        b2 = np.cross(b0, b1)
        out += [p @ b1 / (p @ b0), p @ b2 / (p @ b0)]
    return np.array(out)


def test_h_bearing_is_the_camera_projection_of_the_pylon_ends():
    cam = Camera.from_fov((640, 360), 100.0, rotation=mount_rotation(2.0, -8.0, 3.0), lever_arm=[1.2, 0.1, -0.4])
    rng = np.random.default_rng(5)
    ends = np.array([[60.0, 10.0, 0.0], [60.0, 10.0, -25.0]])
    for _ in range(5):
        x = np.zeros(16)
        x[model.QUAT] = model.euler_to_quaternion(*rng.normal(0.0, 0.3, 3) * [1.0, 0.3, 0.2])
        x[model.POS] = rng.normal(0.0, 3.0, 3) + [0.0, 0.0, -15.0]
        x_meas = x.copy()  # the rays were measured from a nearby pose
        x_meas[model.POS] += rng.normal(0.0, 1.0, 3)
        rays = cam.to_camera(ends, x_meas[model.POS], x_meas[model.QUAT])
        params = bearing.bearing_params(rays[:1], rays[1:], ends[0], ends[1], cam.rotation, cam.lever_arm)[0]
        truth = _chart(cam.to_camera(ends, x[model.POS], x[model.QUAT]), rays)
        assert np.allclose(bearing.h_bearing(x, params), truth, atol=1e-12)
        assert np.allclose(bearing.h_bearing(x_meas, params), 0.0, atol=1e-12)  # measured = predicted
        # first order: a small position step moves the chart as the finite difference says, and a
        # wrap-around free chart has no jump anywhere on the way
        d = np.array([0.3, -0.2, 0.1])
        steps = np.linspace(0.0, 1.0, 11)[:, None] * d
        h = bearing.h_bearing(x + np.pad(steps, ((0, 0), (7, 6))), params)
        assert np.all(np.abs(np.diff(h, 2, axis=0)) < 1e-5)


def test_a_prediction_behind_the_measured_ray_is_finite_and_far():
    ray = np.array([[0.0, 0.0, 1.0]])
    params = bearing.bearing_params(ray, ray, [-50.0, 0.0, 0.0], [-50.0, 0.0, -25.0], mount_rotation(), np.zeros(3))[0]
    x = np.zeros(16)
    x[3] = 1.0
    h = bearing.h_bearing(x, params)  # the pylon is behind the camera
    assert np.all(np.isfinite(h)) and np.all(np.abs(h) >= 1e2)


@pytest.fixture(scope="module")
def flight():
    f = make_flight(8.0, seed=3)
    return f, filter_setup(f, seed=4)


def test_both_backends_give_the_same_bearing_aided_filter_and_numba_compiles_the_bearing(flight):
    f, (x0, P0, Q1, Q2) = flight
    t, p, R, _ = bearing_samples(f, np.random.default_rng(0))
    streams = f.streams(gps=False) + [bearing.bearing_stream(t, p, R)]
    vec = ms.stack_measurements(streams, [(3, 0)])
    rows = fastukf.plan(vec.models, vec.names)  # the kernels' row plan: the bearing's 4 rows, compiled
    assert list(rows.codes) == [fastukf.COMPILED["bearing"]] and list(rows.sel) == [-1] * 4
    out = {be: run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, variant="imm",
                          config=FilterConfig(backend=be, gate_sigma=5.0)) for be in ("numpy", "numba")}
    assert np.abs(out["numpy"].x - out["numba"].x).max() < 1e-9
    assert np.abs(out["numpy"].P - out["numba"].P).max() < 1e-9


def _rmse(res, f, lo, hi):
    inside = (res.time > lo) & (res.time < hi)
    err = np.linalg.norm(res.x[inside, 7:9] - f.truth_fn(res.time[inside])[:, 7:9], axis=1)
    return float(np.sqrt(np.mean(err**2)))


def test_bearings_bring_the_error_between_gates_down_with_gps_jammed():
    f = make_flight(14.0, seed=7)
    x0, P0, Q1, Q2 = filter_setup(f, seed=8)
    jam = (f.t_gps > 4.0) & (f.t_gps < 12.0)  # GPS lost over 8 s: two gates and the dead reckoning between
    gps = ms.gps_stream(f.t_gps[~jam], f.gps[~jam], 2.0)
    t, p, R, _ = bearing_samples(f, np.random.default_rng(1))
    cfg = FilterConfig(gate_sigma=5.0)
    base = run_filter(f.t_u, f.u, f.streams(gps=False) + [gps], x0, P0, Q1, Q2, config=cfg)
    aided = run_filter(f.t_u, f.u, f.streams(gps=False) + [gps, bearing.bearing_stream(t, p, R)], x0, P0, Q1, Q2,
                       config=cfg)
    e_base, e_aided = _rmse(base, f, 4.0, 12.0), _rmse(aided, f, 4.0, 12.0)
    assert e_base > 1.0  # dead reckoning drifts: the case is what it says
    assert e_aided < 0.25 * e_base, f"jammed window RMSE {e_aided:.2f} m with bearings, {e_base:.2f} m without"


def test_a_wrongly_associated_pylon_is_rejected_by_the_gate(flight):
    f, (x0, P0, Q1, Q2) = flight
    t, p, R, which = bearing_samples(f, np.random.default_rng(2), swap=(0,))  # gate 0's rays given gate 1's pylons
    res = run_filter(f.t_u, f.u, f.streams() + [bearing.bearing_stream(t, p, R)], x0, P0, Q1, Q2,
                     config=FilterConfig(gate_sigma=5.0))
    inn = res.innovations["bearing"]
    wrong = which[inn.index] == 0
    assert wrong.sum() > 50
    assert not inn.accepted[wrong].any()  # every wrong sample refused ...
    assert inn.accepted[~wrong].mean() > 0.99  # ... and the right ones kept
    # so the refused samples changed nothing: the path is the one of a run never given them
    right = which != 0
    clean = run_filter(f.t_u, f.u, f.streams() + [bearing.bearing_stream(t[right], p[right], R[right])], x0, P0, Q1,
                       Q2, config=FilterConfig(gate_sigma=5.0))
    k = np.searchsorted(res.time, f.t_u)  # every input stamp is a row of both runs' grids
    k_clean = np.searchsorted(clean.time, f.t_u)
    assert np.abs(res.x[k, 7:10] - clean.x[k_clean, 7:10]).max() < 1e-3  # measured 3e-5 m; ungated 186 m


def test_the_gate_judges_a_sample_by_its_own_noise_not_its_white_equivalent(flight):
    """Bearings weighed by the white equivalent of correlated errors (R x 100 here) but gated by one frame's
    noise (R_gate): the second gate's rays 30 sigma off (both ends, across) are refused; gated by the
    inflated R (3 of its sigma), they are let in."""
    f, (x0, P0, Q1, Q2) = flight
    t, p, R, which = bearing_samples(f, np.random.default_rng(2))
    y = np.zeros((len(t), 4))
    y[which == 1] = 30.0 * np.sqrt(R[0, 0, 0]) * np.array([1.0, 0.0, 1.0, 0.0])  # measured value off by 30 sigma
    accepted, runs = {}, {}
    for name, R_gate in (("own", R), ("inflated", None)):
        stream = ms.MeasurementStream("bearing", t, y, 100.0 * R, bearing.MODEL, params=p, R_gate=R_gate)
        for backend in ("numba", "numpy"):  # the compiled rows' gate reads the row pack's R_gate (row_pack)
            runs[name, backend] = run_filter(f.t_u, f.u, f.streams() + [stream], x0, P0, Q1, Q2,
                                             config=FilterConfig(gate_sigma=5.0, backend=backend))
        inn = runs[name, "numba"].innovations["bearing"]
        accepted[name] = inn.accepted[which[inn.index] == 1].mean()
        assert np.array_equal(inn.accepted, runs[name, "numpy"].innovations["bearing"].accepted)
        np.testing.assert_allclose(runs[name, "numba"].x, runs[name, "numpy"].x, rtol=0, atol=1e-9)
    assert accepted["own"] < 0.05, accepted
    assert accepted["inflated"] > 0.9, accepted


def test_a_stream_refuses_an_R_gate_of_another_shape():
    with pytest.raises(ValueError, match="R_gate"):
        bearing.bearing_stream(np.zeros(2), np.zeros((2, bearing.N_PARAMS)), np.eye(4), R_gate=np.eye(3))
