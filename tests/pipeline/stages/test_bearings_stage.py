"""pipeline.stages.bearings: the noise model's R, the rolling-shutter carry, the stream."""

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from estimation import bearing
from pipeline.stages import bearings as bstage


def _row(base, top, **kw):
    row = {"time": 1.0, "frame": 30, "gate_id": "G1", "lap": 1, "pylon": 0, "north": 60.0, "east": 5.0,
           "base_down": 0.0, "top_north": 60.0, "top_east": 5.0, "top_down": -25.0,
           "lever_x": 0.0, "lever_y": 0.0, "lever_z": 0.0,
           "sigma_cross_base": 1e-3, "sigma_cross_top": 1e-3, "sigma_along_base": 2e-3, "sigma_along_top": 2e-3,
           "rho_cross": 0.5, "dt_base": 0.0, "dt_top": 0.0, "confidence": 1.0}
    row.update(kw)
    for end, r in (("base", base), ("top", top)):
        r = np.asarray(r, float) / np.linalg.norm(r)
        row.update({f"{end}_x": r[0], f"{end}_y": r[1], f"{end}_z": r[2]})
    return pd.DataFrame([row])


def test_R_is_the_stated_noise_across_and_along_the_pylon_axis():
    # a pylon straight ahead: image axis = body -z (up), across = body y; chart ~ angles there
    t = _row([1.0, 0.0, 0.2], [1.0, 0.0, -0.2])
    R = bstage.covariance(t, mount_sigma=0.0)[0]
    assert np.all(np.linalg.eigvalsh(R) > 0)
    B = bearing.ray_basis(t[["base_x", "base_y", "base_z"]].to_numpy(float))[0][:2]
    y = B @ np.array([0.0, 1.0, 0.0])  # the across direction in the base's chart
    y /= np.linalg.norm(y)
    assert np.isclose(y @ R[:2, :2] @ y, 1e-6, rtol=1e-6, atol=0)  # sigma_cross^2
    z = np.array([-y[1], y[0]])
    assert np.isclose(z @ R[:2, :2] @ z, 4e-6, rtol=1e-3, atol=0)  # sigma_along^2
    y_t = bearing.ray_basis(t[["top_x", "top_y", "top_z"]].to_numpy(float))[0][:2] @ np.array([0.0, 1.0, 0.0])
    y_t /= np.linalg.norm(y_t)
    assert np.isclose(y @ R[:2, 2:] @ y_t, 0.5e-6, rtol=1e-3, atol=0)  # rho sigma_b sigma_t across
    R_m = bstage.covariance(t, mount_sigma=1e-3)[0]
    assert np.all(np.linalg.eigvalsh(R_m - R) > -1e-15) and np.trace(R_m - R) > 3e-6  # mounting adds


def test_rolling_shutter_carries_each_end_to_the_stamp():
    omega = np.array([1.6, 0.3, -0.2])  # rad/s: a fast roll
    v0 = np.array([[0.97, 0.1, 0.2], [0.96, -0.05, -0.27]])
    v0 /= np.linalg.norm(v0, axis=1, keepdims=True)
    dt = np.array([0.004, -0.006])
    # the body turns by omega dt: a fixed direction reads R(omega dt)^T v0 in body axes at t + dt
    seen = np.stack([Rotation.from_rotvec(omega * d).inv().apply(v) for v, d in zip(v0, dt, strict=True)])
    gyro = (np.array([0.0, 2.0]), np.tile(omega, (2, 1)))
    carried = bstage.rolling_shutter(seen, dt, np.array([1.0, 1.0]), gyro)
    assert np.abs(carried - v0).max() < 5e-5  # second order in omega dt (1e-2 rad): ~5e-5
    assert np.abs(seen - v0).max() > 40 * np.abs(carried - v0).max()  # without it: 2 mrad (1.6 px at f = 720)


def test_an_unresolved_tip_widens_only_the_tops_along_sigma():
    from types import SimpleNamespace

    from pipeline.stages.bearings import FRAME_PX, WHITE_PX, bearings_frame, white_table
    from vision.bearings import PylonBearingObs

    ray = np.array([1.0, 0.0, 0.0])
    obs = [PylonBearingObs(0.1 * i, i, "G1", 1, 0, ray, ray, np.zeros(3), np.array([0.0, 0.0, -24.0]), 0.9,
                           np.full((2, 2), 2e-3), np.zeros(2), tip) for i, tip in enumerate((0.0, 3.0))]
    t = bearings_frame(obs, SimpleNamespace(rotation=np.eye(3), lever_arm=np.zeros(3)))  # one frame's sigmas
    sig = FRAME_PX
    assert np.allclose(t["sigma_along_top"], [sig[3] * 2e-3, np.hypot(sig[3], 3.0) * 2e-3])
    assert np.allclose(t["sigma_along_base"], sig[2] * 2e-3)
    assert np.allclose(t["sigma_cross_base"], sig[0] * 2e-3) and np.allclose(t["sigma_cross_top"], sig[1] * 2e-3)
    w = white_table(t)  # their white equivalent, the tip's part scaled with the top's along sigma
    assert np.allclose(w["sigma_along_top"], [WHITE_PX[3] * 2e-3, np.hypot(1.0, 3.0 / sig[3]) * WHITE_PX[3] * 2e-3])
    assert np.allclose(w["sigma_cross_top"], WHITE_PX[1] * 2e-3) and np.allclose(w["sigma_along_base"],
                                                                                  WHITE_PX[2] * 2e-3)


def test_white_factor_measures_the_variance_factor_of_frame_to_frame_correlated_errors():
    """Along a track, errors correlated frame to frame (AR(1), rho = 0.8: variance factor 1 + 2 sum rho^k = 9)
    average down 9 times slower than white ones: white_factor (how WHITE_PX was measured) finds that."""
    rng = np.random.default_rng(3)
    rows, err = [], []
    for track in range(40):
        e = np.zeros(90)
        for k in range(1, 90):
            e[k] = 0.8 * e[k - 1] + np.sqrt(1 - 0.8**2) * rng.normal()
        rows += [{"gate_id": "G1", "lap": track, "pylon": 0, "frame": f} for f in range(90)]
        err.append(e)
    g = bstage.white_factor(pd.DataFrame(rows), np.concatenate(err), clip_px=10.0)
    assert 7.0 < g < 10.0, g  # 9 less the lags beyond 15 frames (0.8^16: 3 %) and the finite tracks
    white = np.concatenate([rng.normal(size=90) for _ in range(40)])
    assert 0.7 < bstage.white_factor(pd.DataFrame(rows), white, clip_px=10.0) < 1.3  # white: 1


def test_the_altitude_jacobian_is_the_charts_derivative_in_the_down_position():
    from estimation import model

    rng = np.random.default_rng(4)
    ends = np.array([[90.0, 25.0, 0.0], [90.0, 25.0, -25.0]])
    lever = np.zeros(3)
    for _ in range(4):
        x = np.zeros(16)
        x[model.QUAT] = model.euler_to_quaternion(*(rng.normal(0.0, 0.4, 3) * [1.0, 0.3, 1.0]))
        x[model.POS] = [0.0, 0.0, -15.0] + rng.normal(0.0, 3.0, 3)
        R_bn = model.rotation_body_to_ned(x[model.QUAT])
        rays = (ends - x[model.POS]) @ R_bn
        params = bearing.bearing_params(rays[:1], rays[1:], ends[0], ends[1], np.eye(3), lever)[0]
        step = np.zeros(16)
        step[9] = 1e-3
        fd = (bearing.h_bearing(x + step, params) - bearing.h_bearing(x - step, params)) / 2e-3
        J = bstage.altitude_jacobian(rays[:1], rays[1:], np.array([25.0]), R_bn[2:3])[0]
        assert np.allclose(J, fd, rtol=1e-4, atol=1e-9)
        # the AHRS' roll and pitch give that down direction
        euler = np.array([model.quaternion_to_euler(x[model.QUAT])])
        assert np.allclose(bstage.down_in_body(np.array([1.0]), (np.array([0.0, 2.0]), np.repeat(euler, 2, 0))),
                           R_bn[2:3], atol=1e-12)


def test_a_baro_offset_the_filters_do_not_carry_leaves_the_bearing_aided_filter_consistent():
    """The filter's altitude follows a 3 m baro offset (no state of it); the bearings see the true heights.
    Without the consider term the filter explained the difference with pitch and range: horizontal
    position + attitude NEES ~200 for 5 dof (seeds 0-2); with it ~5."""
    import dataclasses

    from estimation import attitude, model
    from estimation.filters import FilterConfig, run_filter
    from tests.support.bearing_flight import bearing_samples, gates
    from tests.support.est_flight import filter_setup, make_flight

    f = make_flight(14.0, seed=1)
    f = dataclasses.replace(f, baro=f.baro + 3.0)
    x0, P0, Q1, Q2 = filter_setup(f, seed=11)
    t, p, R, _ = bearing_samples(f, np.random.default_rng(21), sigma_px=2.0)
    t_gate, _ = gates(f)
    far = t_gate[np.minimum(np.searchsorted(t_gate, t), len(t_gate) - 1)] - t >= 1.0  # ~80 m and more
    t, p, R = t[far], p[far], R[far]
    down = model.rotation_body_to_ned(f.truth_fn(t)[:, model.QUAT])[:, 2, :]
    J = bstage.altitude_jacobian(p[:, 6:9], p[:, 15:18], p[:, 20] - p[:, 23], down)  # rows b0 of the bases
    nees = {}
    for name, RR in (("without", R), ("with", R + len(t) * 3.0**2 * np.einsum("ni,nj->nij", J, J))):
        res = run_filter(f.t_u, f.u, f.streams() + [bearing.bearing_stream(t, p, RR)], x0, P0, Q1, Q2,
                         config=FilterConfig(gate_sigma=5.0))
        m = res.time > 3.0
        err, C = attitude.error_chart(f.truth_fn(res.time[m]), res.x[m], res.P[m], model.QUAT)
        k = [3, 4, 5, 6, 7]  # attitude, horizontal position
        e, S = err[:, k], C[:, k][:, :, k]
        nees[name] = float(np.mean(np.einsum("ki,ki->k", e, np.linalg.solve(S, e[..., None])[..., 0])))
    assert nees["without"] > 50.0  # the case is what it says: the offset makes the filter overconfident
    assert nees["with"] < 2.0 * 5, nees
