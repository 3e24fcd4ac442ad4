"""Pylon bearings between the vision stage and the estimators: the table, its noise model, the stream.

Vision (vision.bearings) emits, per identified pylon and frame, the camera-frame rays to the pylon's base
and top and the lens' angle of one pixel there.  Here they become the ``bearings.csv`` table
(pipeline.io.bearings: rays in body axes, the camera's mounting applied; the detector's angular sigmas)
and the estimators' measurement stream (estimation.bearing).

Noise model (docs/estimation.md, "Bearings"), per end of the pylon, in the chart about the measured ray:

    R_end = (s_c k_c)^2 c c^T + (s_a k_a)^2 a a^T          (a: the pylon's image axis, c across it)

with k the lens' angle of one pixel there (vision.bearings.pixel_scales), s_c / s_a the detector's pixel
sigmas across / along the axis, MEASURED on rendered clips against the projected truth
(bench/bench_bearing_noise.py; the table in docs/estimation.md), and the two ends' across-axis errors
correlated by ``RHO_CROSS`` (one azimuth is fitted to the pylon's whole centre line).  The camera's
mounting (boresight) error ``MOUNT_SIGMA`` rotates both rays alike: J sigma_m^2 J^T with J the charts'
derivative with respect to a small rotation.  It is a bias of the installation, entered as noise: a
consider-like inflation that keeps the NEES honest while the pixel noise averages down.

The altitude's slow error (``altitude_jacobian``, docs/estimation.md "The baro's slow error and the
bearings"): the filters' altitude follows the baro, whose zero-setting offset and drift (the sensor specs'
``baro_offset``, ``baro_drift``) are one error for the whole log and no state of the filters (the robust
profile adds their variance to the estimate's vertical variance afterwards).  The bearings see the pylons'
ends at their true heights above the water, so that error enters every bearing as J_z dz with J_z the
charts' derivative with respect to the aircraft's down position.  Unmodelled, the filter explained it with
pitch and range (measured: 0.3 -> 0.6 deg pitch error and 84-96 % horizontal 0.99 coverage in the
Monte Carlo's jams; with the simulator's baro error set to 0, 100 %).  It is entered as a consider term
var_eff J_z J_z^T, var_eff the error's white equivalent over the rows that share it: every row of the log
(the offset is one constant), var_eff = N var(t), which leaves the bearings no weight along J_z, their
information about azimuth, range and attitude otherwise untouched.

The detector's errors are correlated from frame to frame along a track: the vision's bearings are weighed by
their white equivalent (``WHITE_PX``, ``white_table``) and gated by one frame's noise (``R_gate`` of the
stream: an outlier is one frame far outside its own noise); the table carries one frame's sigmas.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from estimation import attitude
from pipeline.io.bearings import BEARING_COLUMNS, empty_bearings
from vision import bearings as vision_bearings

# Detector pixel noise at the pylon ends [px], MEASURED once on the three TUNING clips of bench/vision_clips.py
# (solid-noon-fisheye, banded-overcast-pinhole, asymmetric-dusk-fisheye: every design, both lenses, three
# lights; bench/bench_bearing_noise.py, docs/estimation.md "Pylon bearings") with the ends at their edges'
# 50 % points (vision.ends): the pooled 68th percentile of |error| against the projected truth, across 1.29
# (base) / 2.09 (top) -> 2.0, along 0.89 / 0.39 -> 1.0 (medians within 0.3 px: no bias left to remove); the
# two ends' across errors correlate by -0.33 to +0.76 from clip to clip -> 0.  Heavier tails (p95 of 5-15 px:
# a base hidden by the canopy frame, dusk) are the innovation gate's.  The other clips only test it.
SIGMA_CROSS_PX = 2.0
SIGMA_ALONG_PX = vision_bearings.SIGMA_ALONG_PX  # the one definition, beside the vision's own use of it
RHO_CROSS = 0.0
# One frame's errors (across base, across top, along base, along top) [px]: what the Monte Carlo draws, white
FRAME_PX = (SIGMA_CROSS_PX, SIGMA_CROSS_PX, SIGMA_ALONG_PX, SIGMA_ALONG_PX)
# The detector's errors are correlated from frame to frame along a track (the same edge, glint or background
# for many frames): a filter that takes every frame must use their white equivalent, sigma^2 (1 + 2 sum_k rho_k),
# or it counts one error many times (cf. pipeline.io.sensor_specs.white_equivalent).  MEASURED once on the same
# three TUNING clips (bench/bench_bearing_noise.py, white_factor: lags up to 15 frames = 0.5 s, rows within
# 5 sigma of the model, pooled over the clips' tracks; 345 / 234 / 109 rows): rms 1.44 / 1.79 / 1.06 / 1.46 px,
# white equivalent 2.45 / 5.85 / 1.59 / 2.42 px (day clips' variance factors 6-18, dusk's 0.1-1.6) -> the weights
# of the vision's bearings.
WHITE_PX = (2.5, 5.9, 1.6, 2.4)
# Boresight of a camera mount calibrated against a known target: 0.1 deg (1.7 mrad) -- at a 50 m pylon 9 cm
MOUNT_SIGMA = np.radians(0.1)
# Which frames: every EVERY-th frame of a pylon track (module docstring of choose_frames)
EVERY = 1


def bearings_frame(observations, camera) -> pd.DataFrame:
    """vision.bearings.PylonBearingObs -> the bearings table (rays turned into body axes), with one frame's
    angular sigmas (``FRAME_PX`` through the lens' local scale)."""
    if not observations:
        return empty_bearings()
    rot = np.asarray(camera.rotation, dtype=float)  # camera -> body
    base = np.array([o.base for o in observations]) @ rot.T
    top = np.array([o.top for o in observations]) @ rot.T
    k = np.array([o.rad_per_px for o in observations])  # (n, end, direction)
    tip = np.array([o.top_sigma_px for o in observations])  # an unresolved tip's along sigma (vision.bearings)
    lever = np.broadcast_to(np.asarray(camera.lever_arm, dtype=float), (len(observations), 3))
    frame = pd.DataFrame({
        "time": [o.time for o in observations], "frame": [o.frame for o in observations],
        "gate_id": [o.gate_id for o in observations], "lap": [o.lap for o in observations],
        "pylon": [o.pylon for o in observations],
        "base_x": base[:, 0], "base_y": base[:, 1], "base_z": base[:, 2],
        "top_x": top[:, 0], "top_y": top[:, 1], "top_z": top[:, 2],
        "north": [o.base_ned[0] for o in observations], "east": [o.base_ned[1] for o in observations],
        "base_down": [o.base_ned[2] for o in observations],
        "top_north": [o.top_ned[0] for o in observations], "top_east": [o.top_ned[1] for o in observations],
        "top_down": [o.top_ned[2] for o in observations],
        "lever_x": lever[:, 0], "lever_y": lever[:, 1], "lever_z": lever[:, 2],
        "sigma_cross_base": FRAME_PX[0] * k[:, 0, 0], "sigma_cross_top": FRAME_PX[1] * k[:, 1, 0],
        "sigma_along_base": FRAME_PX[2] * k[:, 0, 1], "sigma_along_top": np.hypot(FRAME_PX[3], tip) * k[:, 1, 1],
        "rho_cross": RHO_CROSS, "dt_base": [o.row_dt[0] for o in observations],
        "dt_top": [o.row_dt[1] for o in observations], "confidence": [o.confidence for o in observations],
    })  # fmt: skip
    keep = np.all(np.isfinite(frame.select_dtypes("number").to_numpy(float)), axis=1)
    return frame[keep].astype(BEARING_COLUMNS).reset_index(drop=True)


WHITE_MAX_LAG = 15  # frames (0.5 s at 30 fps): the tuning clips' residual autocorrelation is <= 0.15 at 20 frames


def white_factor(table: pd.DataFrame, err: np.ndarray, clip_px: float, max_lag: int = WHITE_MAX_LAG) -> float:
    """Variance factor g = 1 + 2 sum_k rho_k (k = 1 .. max_lag frames) of one error component along each
    pylon track (gate, lap, pylon; by frame, missing frames skipped): a filter that assimilates every frame
    must use g sigma^2 per frame, or it counts one error g times (cf. pipeline.io.sensor_specs.white_equivalent).
    Rows beyond ``clip_px`` (5 sigma of the model: the gate's) are left out.  Pooled: sums of lagged products
    over all tracks."""
    sums = np.zeros(max_lag + 1)
    for _, g in table.assign(_e=err).groupby(["gate_id", "lap", "pylon"]):
        g = g.sort_values("frame")
        ok = np.abs(g["_e"].to_numpy()) < clip_px
        fr = g["frame"].to_numpy()[ok]
        if not len(fr):
            continue
        s = pd.Series(g["_e"].to_numpy()[ok], index=fr).reindex(range(fr[0], fr[-1] + 1)).to_numpy()
        for k in range(min(max_lag + 1, len(s))):
            a, b = s[: len(s) - k], s[k:]
            m = np.isfinite(a) & np.isfinite(b)
            sums[k] += float(np.sum(a[m] * b[m]))
    return float(1.0 + 2.0 * sums[1:].sum() / sums[0]) if sums[0] > 0 else np.nan


def altitude_jacobian(base: np.ndarray, top: np.ndarray, height: np.ndarray, down: np.ndarray) -> np.ndarray:
    """J_z (n, 4) [rad/m]: derivative of the charts (base 2, top 2; estimation.bearing) with respect to the
    aircraft's down position, from the measured body-axis rays (n, 3), the pylon's height (n,) [m] and the
    NED down direction in body axes (n, 3) (from the AHRS' roll and pitch).

    Moving down by dz moves d = R^T (p - x_E) - l by -down dz, so each chart moves by -B down dz / rho
    (B: its rows b1 b2, rho: the range to that end).  The ranges from the rays' elevations el above the
    horizontal: the pylon's horizontal distance D = H / (tan el_top - tan el_base), rho = D / cos el
    (a vertical pylon; an asymmetric cone's lean of a few metres changes J_z by that few percent)."""
    from estimation.bearing import ray_basis

    down = down / np.linalg.norm(down, axis=1, keepdims=True)
    rays = [r / np.linalg.norm(r, axis=1, keepdims=True) for r in (base, top)]
    sin_el = [np.clip(-np.sum(r * down, axis=1), -0.999, 0.999) for r in rays]
    tan_el = [s / np.sqrt(1.0 - s**2) for s in sin_el]
    dist = np.clip(height / np.maximum(tan_el[1] - tan_el[0], 1e-6), 1.0, 1e5)
    out = []
    for r, s in zip(rays, sin_el, strict=True):
        rho = dist / np.sqrt(1.0 - s**2)
        out.append(-np.einsum("nij,nj->ni", ray_basis(r)[:, :2], down) / rho[:, None])
    return np.concatenate(out, axis=1)


def white_table(table: pd.DataFrame, white=WHITE_PX) -> pd.DataFrame:
    """The table with each sigma column scaled from one frame's (``FRAME_PX``) to its white equivalent ``white``
    (an unresolved tip's part of the top's along sigma with it: its bias runs over tens of frames too)."""
    out = table.copy()
    for col, w, f in zip(["sigma_cross_base", "sigma_cross_top", "sigma_along_base", "sigma_along_top"], white,
                         FRAME_PX, strict=True):
        out[col] = out[col] * (w / f)
    return out


def covariance(table: pd.DataFrame, mount_sigma: float = MOUNT_SIGMA, altitude=None) -> np.ndarray:
    """R (n, 4, 4) [rad^2] of the table's rows in the chart of estimation.bearing (module docstring).

    ``altitude`` = (J_z (n, 4), var_eff (n,) [m^2]): the altitude's slow error as a consider term."""
    from estimation.bearing import ray_basis

    rays = [table[c].to_numpy(float) for c in (["base_x", "base_y", "base_z"], ["top_x", "top_y", "top_z"])]
    axis3 = rays[1] - rays[0]  # base -> top, the pylon's image axis for both ends
    n = len(table)
    R = np.zeros((n, 4, 4))
    cross, along, jac = [], [], []
    for b0 in rays:
        B = ray_basis(b0)[:, :2]  # (n, 2, 3) rows b1 b2
        a = axis3 - np.sum(axis3 * b0, axis=1, keepdims=True) * b0
        a /= np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
        c = np.cross(b0, a)
        along.append(np.einsum("nij,nj->ni", B, a))
        cross.append(np.einsum("nij,nj->ni", B, c))
        jac.append(-B @ attitude.skew(b0))  # d chart / d small rotation: delta b0 = dtheta x b0
    s_c = table[["sigma_cross_base", "sigma_cross_top"]].to_numpy(float)
    s_a = table[["sigma_along_base", "sigma_along_top"]].to_numpy(float)
    rho = table["rho_cross"].to_numpy(float)
    for i in range(2):
        sl = slice(2 * i, 2 * i + 2)
        R[:, sl, sl] = (s_c[:, i, None, None] ** 2 * np.einsum("ni,nj->nij", cross[i], cross[i])
                        + s_a[:, i, None, None] ** 2 * np.einsum("ni,nj->nij", along[i], along[i]))
    off = (rho * s_c[:, 0] * s_c[:, 1])[:, None, None] * np.einsum("ni,nj->nij", cross[0], cross[1])
    R[:, 0:2, 2:4] = off
    R[:, 2:4, 0:2] = np.swapaxes(off, 1, 2)
    J = np.concatenate(jac, axis=1)  # (n, 4, 3)
    R = R + mount_sigma**2 * J @ np.swapaxes(J, 1, 2)
    if altitude is not None:
        J_z, var = altitude
        R = R + np.asarray(var, dtype=float)[:, None, None] * np.einsum("ni,nj->nij", J_z, J_z)
    return R


def choose_frames(table: pd.DataFrame, every: int = EVERY) -> pd.DataFrame:
    """Every ``every``-th frame of each pylon's track (by frame number): the choice of docs/estimation.md."""
    if every <= 1 or not len(table):
        return table
    return table[(table["frame"] % every) == 0].reset_index(drop=True)


def rolling_shutter(rays: np.ndarray, dt: np.ndarray, t: np.ndarray, gyro) -> np.ndarray:
    """Body-axis rays (n, 3) seen at ``t + dt`` carried to ``t`` with the gyro (t_g (m,), rates (m, 3) [rad/s]):
    a fixed direction turns in body axes as dv/dt = -omega x v, so v(t) = v(t + dt) + dt omega x v."""
    if gyro is None or not np.any(dt):
        return rays
    t_g, w = gyro
    omega = np.stack([np.interp(t + dt, t_g, w[:, i]) for i in range(3)], axis=1)
    v = rays + dt[:, None] * np.cross(omega, rays)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def down_in_body(t: np.ndarray, ahrs) -> np.ndarray:
    """NED down in body axes (n, 3) at the times t from the AHRS ((m,) times, (m, 3) roll pitch yaw [rad]):
    the third row of R_B^NED, [-sin pitch, sin roll cos pitch, cos roll cos pitch]."""
    t_a, euler = ahrs
    roll, pitch = (np.interp(t, t_a, np.unwrap(euler[:, i])) for i in (0, 1))
    return np.stack([-np.sin(pitch), np.sin(roll) * np.cos(pitch), np.cos(roll) * np.cos(pitch)], axis=1)


def bearing_stream(table: pd.DataFrame, every: int = EVERY, mount_sigma: float = MOUNT_SIGMA, gyro=None,
                   altitude=None, white=WHITE_PX):
    """The estimators' stream (estimation.bearing) of a bearings table, or None for an empty one.  ``gyro``
    ((m,) times, (m, 3) body rates): each end's ray carried from its row time to the row's stamp
    (:func:`rolling_shutter`; the gyro bias, ~0.2 deg/s, moves a ray by < 0.02 mrad over a 20 ms readout).
    ``altitude`` = (ahrs ((m,) times, (m, 3) roll pitch yaw [rad]), variance: callable of the rows' times ->
    (n,) [m^2], the filters' altitude's slow error): its consider term (module docstring), white-equivalent
    over the n rows of the stream that share it.  ``white``: the white equivalent of the errors' frame-to-frame
    correlation (``WHITE_PX``, the detector's; None: white errors, the Monte Carlo's), with which the samples
    are weighed; the innovation gate judges each one by one frame's noise and one sample's share of the
    altitude error (``R_gate``): an outlier is one frame far outside its own noise."""
    from estimation.bearing import bearing_params
    from estimation.bearing import bearing_stream as make_stream

    table = choose_frames(table, every)
    if not len(table):
        return None
    t = table["time"].to_numpy(float)
    base = rolling_shutter(table[["base_x", "base_y", "base_z"]].to_numpy(float), table["dt_base"].to_numpy(float), t,
                           gyro)
    top = rolling_shutter(table[["top_x", "top_y", "top_z"]].to_numpy(float), table["dt_top"].to_numpy(float), t, gyro)
    p_base = table[["north", "east", "base_down"]].to_numpy(float)
    p_top = table[["top_north", "top_east", "top_down"]].to_numpy(float)
    lever = table[["lever_x", "lever_y", "lever_z"]].to_numpy(float)
    params = bearing_params(base, top, p_base, p_top, np.eye(3), lever)  # rays already in body axes
    alt = gate_alt = None
    if altitude is not None:
        ahrs, variance = altitude
        J_z = altitude_jacobian(base, top, table["base_down"].to_numpy(float) - table["top_down"].to_numpy(float),
                                down_in_body(t, ahrs))
        var = np.asarray(variance(t), dtype=float)
        alt, gate_alt = (J_z, len(table) * var), (J_z, var)  # one error shared by all n rows; one row's share
    R = covariance(table if white is None else white_table(table, white), mount_sigma, alt)
    R_gate = None if white is None and altitude is None else covariance(table, mount_sigma, gate_alt)
    return make_stream(t, params, R, R_gate=R_gate)
