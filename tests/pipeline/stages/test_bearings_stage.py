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

    from pipeline.stages.bearings import SIGMA_ALONG_PX, SIGMA_CROSS_PX, bearings_frame
    from vision.bearings import PylonBearingObs

    ray = np.array([1.0, 0.0, 0.0])
    obs = [PylonBearingObs(0.1 * i, i, "G1", 1, 0, ray, ray, np.zeros(3), np.array([0.0, 0.0, -24.0]), 0.9,
                           np.full((2, 2), 2e-3), np.zeros(2), tip) for i, tip in enumerate((0.0, 3.0))]
    t = bearings_frame(obs, SimpleNamespace(rotation=np.eye(3), lever_arm=np.zeros(3)))
    assert np.allclose(t["sigma_along_top"], [SIGMA_ALONG_PX * 2e-3, np.hypot(SIGMA_ALONG_PX, 3.0) * 2e-3])
    assert np.allclose(t["sigma_along_base"], SIGMA_ALONG_PX * 2e-3)
    assert np.allclose(t["sigma_cross_top"], SIGMA_CROSS_PX * 2e-3)
