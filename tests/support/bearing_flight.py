"""Pylon bearings drawn from the truth of the synthetic flight (tests/support/est_flight.py).

A "gate" is passed every ``spacing`` seconds: two vertical 25 m pylons 8 m either side of the true
path at that instant, spanning the flight altitude (base 12 m below, top 13 m above the aircraft, as
a race flies between base and top).  A forward camera (optical axis = body x, image right = body y)
sees each pylon from ``lead`` s to 0.3 s before its gate; every 30 fps frame in which both ends are
within 50 deg of the optical axis gives one bearing sample with pixel noise ``sigma_px`` at focal
length ``f_px`` (isotropic: R = (sigma_px / f_px)^2 I in the chart, its small-angle form).
"""

from __future__ import annotations

import numpy as np

from estimation import bearing, model

BODY_FROM_CV = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # camera -> body FRD
LEVER = np.array([1.5, 0.0, -0.5])  # m, body


def gates(flight, spacing=3.0, first=2.0):
    """(t_gate (G,), pylons (G, 2, 2, 3): gate x left/right x base/top, NED)."""
    tg = np.arange(first, flight.t_u[-1] - 0.5, spacing)
    x = flight.truth_fn(tg)
    vel = np.einsum("nij,nj->ni", model.rotation_body_to_ned(x[:, model.QUAT]), x[:, model.VEL])
    along = vel[:, :2] / np.linalg.norm(vel[:, :2], axis=1, keepdims=True)
    right = np.stack([-along[:, 1], along[:, 0]], axis=1)
    out = np.zeros((tg.size, 2, 2, 3))
    for s, side in enumerate((-8.0, 8.0)):
        ne = x[:, 7:9] + side * right
        out[:, s, 0] = np.c_[ne, x[:, 9] + 12.0]
        out[:, s, 1] = np.c_[ne, x[:, 9] - 13.0]
    return tg, out


def camera_rays(x, points):
    """Unit rays (3,) in the camera frame from state x (16,) to NED points (k, 3)."""
    r = model.rotation_body_to_ned(x[model.QUAT])
    body = (points - x[model.POS]) @ r - LEVER
    cam = body @ BODY_FROM_CV  # R_cb^T body
    return cam / np.linalg.norm(cam, axis=1, keepdims=True)


def bearing_samples(flight, rng, sigma_px=1.0, f_px=640.0, lead=3.0, spacing=3.0, swap=()):
    """(times, params (n, 27), R (n, 4, 4), gate index (n,)).  ``swap``: gate indices whose samples are
    given the pylon ends of the next gate (a wrong association)."""
    tg, pyl = gates(flight, spacing)
    sig = sigma_px / f_px
    times, params, which = [], [], []
    for g, t_gate in enumerate(tg):
        for t in np.arange(t_gate - lead, t_gate - 0.3, 1.0 / 30.0):
            if t < flight.t_u[0] or t > flight.t_u[-1]:
                continue
            x = flight.truth_fn(np.array([t]))[0]
            for s in range(2):
                rays = camera_rays(x, pyl[g, s])
                if np.any(rays[:, 2] < np.cos(np.radians(50.0))):
                    continue
                noisy = rays + sig * rng.normal(size=(2, 3))
                noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
                ends = pyl[min(g + 1, len(tg) - 1), s] if g in swap else pyl[g, s]
                params.append(bearing.bearing_params(noisy[:1], noisy[1:], ends[0], ends[1], BODY_FROM_CV, LEVER)[0])
                times.append(t)
                which.append(g)
    n = len(times)
    R = np.broadcast_to(sig**2 * np.eye(4), (n, 4, 4)).copy()
    return np.array(times), np.array(params), R, np.array(which)
