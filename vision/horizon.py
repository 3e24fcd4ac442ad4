"""The camera's roll (and pitch) from the horizon, for footage without telemetry (no AHRS).

Over water the horizon is the one line that crosses the whole image: above it the sky, below it the water,
and the two differ in brightness and colour under every light (the sky is the light source; water reflects
a part of it).  For a hypothesised camera attitude (roll, pitch; the heading does not move the horizon) the
sky is the set of pixels whose ray points above the level plane (through the camera model, so a fisheye's
curved horizon is modelled as well as a pinhole's straight one).  The attitude that best splits the image
into two classes - between-class scatter p (1 - p) |mean_sky - mean_water|^2 of (Y, Cb, Cr), the sky the
brighter class - is the horizon's.  Measured on an 80 px wide image (the horizon is a whole-image feature),
on a 3 deg roll x 6 deg pitch grid, then 1 x 2 deg about its best; within ``WINDOW`` of the last frame's
roll when it is known.

A frame where no split stands out (the horizon out of view in a steep pull, or a uniform haze: between-class
scatter under ``MIN_SCATTER``) gives None: the caller keeps the last roll.  The earth's dip below the level
plane at race heights (~0.15 deg at 25 m) and a distant shore along the horizon are far below the grid step.
"""

from __future__ import annotations

import cv2
import numpy as np

from vision.planes import Planes

WIDTH = 40  # [px] analysis width, about (an integer fraction of the chroma plane: a fast area average); ~2.5 deg a
#              pixel across a 100 deg lens, the split fits the line to a fraction of that
WINDOW = np.radians(25.0)  # [rad] roll search about the last frame's (roll rates of ~200 deg/s: 7 deg a frame)
PITCH_RANGE = np.radians(30.0)  # [rad] level-flight pitch range searched
COARSE = (np.radians(3.0), np.radians(6.0))  # [rad] roll, pitch steps of the first search; then 1 x 2 deg about it
MIN_SCATTER = 25.0  # [DN^2] between-class scatter of a visible horizon: a 10 DN step over half the image
#                     (p (1 - p) = 1/4 x 100); haze or one class only: less
_RAYS: dict[tuple, tuple[np.ndarray, np.ndarray, object]] = {}


def _rays(camera, shape: tuple[int, int], pixel: int):
    """Camera-frame rays of the centres of the analysis pixels (``pixel`` full-resolution px each)."""
    key = (id(camera), shape, pixel)
    if key not in _RAYS:
        h, w = shape
        u, v = np.meshgrid((np.arange(w) + 0.5) * pixel - 0.5, (np.arange(h) + 0.5) * pixel - 0.5)
        rays, ok = camera.bearings(np.stack([u.ravel(), v.ravel()], axis=1))
        _RAYS.clear()
        _RAYS[key] = (np.where(ok[:, None], rays, 0.0), ok, camera)  # the camera held: its id is not reused
    return _RAYS[key][:2]


def horizon_attitude(planes: Planes, camera, prior_roll: float | None = None) -> tuple[float, float] | None:
    """(roll, pitch) [rad] of the camera's level frame from the horizon, or None when no horizon is seen."""
    h2, w2 = planes.cb.shape
    f = max(int(round(w2 / WIDTH)), 1)
    size = (max(w2 // f, 1), max(h2 // f, 1))
    crops = (planes.y[: 2 * f * size[1], : 2 * f * size[0]], planes.cb[: f * size[1], : f * size[0]],
             planes.cr[: f * size[1], : f * size[0]])
    chans = [cv2.resize(c, size, interpolation=cv2.INTER_AREA).astype(np.float32).ravel() for c in crops]
    rays, ok = _rays(camera, (size[1], size[0]), 2 * f)
    x = np.stack(chans, axis=1)[ok]  # (valid pixels, 3)
    rays = rays[ok]
    span = np.pi if prior_roll is None else WINDOW
    centre = 0.0 if prior_roll is None else prior_roll
    rolls = centre + np.arange(-span, span + 1e-9, COARSE[0])
    pitches = np.arange(-PITCH_RANGE, PITCH_RANGE + 1e-9, COARSE[1])
    best = _best_split(x, rays, camera, rolls, pitches)
    if best is None:
        return None
    r0, p0 = best[1], best[2]
    fine = _best_split(x, rays, camera, r0 + np.radians(np.arange(-3.0, 3.1, 1.0)),
                       p0 + np.radians(np.arange(-6.0, 6.1, 2.0)))
    r, p = (fine[1], fine[2]) if fine is not None and fine[0] >= best[0] else (r0, p0)
    return float(np.angle(np.exp(1j * r))), float(p)


def _best_split(x, rays, camera, rolls, pitches):
    """(scatter, roll, pitch) of the best sky/water split over the grid, or None below MIN_SCATTER."""
    grid_r, grid_p = np.meshgrid(rolls, pitches, indexing="ij")
    r, p = grid_r.ravel(), grid_p.ravel()
    # world up in camera axes: -(row 2 of R_B^NED(roll, pitch, 0)) @ R_camera->body
    # (vision.geometry.rotation_from_euler)
    ups = -np.stack([-np.sin(p), np.sin(r) * np.cos(p), np.cos(r) * np.cos(p)], axis=1) @ camera.rotation
    sky = (rays @ ups.T) > 0.0  # (pixels, hypotheses)
    n_s = sky.sum(axis=0).astype(float)
    n = float(len(x))
    n_w = n - n_s
    sum_s = x.T @ sky.astype(np.float32)  # (3, hypotheses)
    total = x.sum(axis=0)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        mu_s = sum_s / n_s
        mu_w = (total - sum_s) / n_w
    scatter = (n_s / n) * (n_w / n) * np.sum((mu_s - mu_w) ** 2, axis=0)
    scatter = np.where((mu_s[0] > mu_w[0]) & (n_s > 0) & (n_w > 0), scatter, -np.inf)  # the sky is brighter
    i = int(np.argmax(scatter))
    if not scatter[i] >= MIN_SCATTER:
        return None
    return float(scatter[i]), float(grid_r.ravel()[i]), float(grid_p.ravel()[i])
