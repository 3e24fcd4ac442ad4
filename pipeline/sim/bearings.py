"""Pylon bearings drawn from a simulated race's truth, with the detector's measured pixel noise.

The Monte Carlo study's stand-in for the vision stage's per-frame bearings (vision.bearings), as
``fixes_from_truth`` is for its passages: for every passage of the race, each of the gate's two pylons in
every 30 fps frame of the ``LEAD`` seconds before it (the pylon tracks of a passage: in view 2-4 s before
the gate), when both of its ends project inside the image by ``MARGIN_PX`` and it spans at most the
detector's ``vision.bearings.MAX_SPAN`` (the frames the vision stage uses).  The true pose is taken at the
frame's centre-row time (rolling shutter); the ends' pixels get the noise of pipeline.stages.bearings
(across the pylon's image axis ``SIGMA_CROSS_PX`` with the two ends correlated by ``RHO_CROSS``, along it
``SIGMA_ALONG_PX``, white from frame to frame: estimated with ``bearings_white=False``) and are
back-projected through the lens, so the rays carry the lens' local scale as the detector's do.  What the
study leaves out: the detector's misses, the rolling-shutter spread between the two ends' rows and the
errors' frame-to-frame correlation (measured on the rendered clips instead, bench/bench_bearing_noise.py).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from estimation import attitude
from pipeline.stages import bearings as bstage
from vision.bearings import MAX_SPAN, PylonBearingObs, pixel_scales, span
from vision.camera import Camera

FPS = 30.0
LEAD = 3.0  # s before the passage: the pylon tracks of a passage (2-4 s in view)
MARGIN_PX = 4.0  # both ends this far inside the image (the detector's whole-pylon test: 2 x end_px)
MIN_RANGE = 5.0  # m, nearer pylons are not predicted (vision.params.GuideParams.min_range)


def bearings_from_truth(race, rng: np.random.Generator, camera: Camera | None = None) -> pd.DataFrame:
    camera = camera or Camera.default((1280, 720))
    track = race.track
    t_lo, t_hi = float(race.truth_highrate["time"].iloc[0]), float(race.truth_highrate["time"].iloc[-1])
    obs = []
    for _, p in race.passages.iterrows():
        gate = track.gate(str(p["gate_id"]))
        t_pass = float(p["time"])
        frames = np.arange(np.ceil((t_pass - LEAD) * FPS), np.floor(t_pass * FPS) + 1).astype(int)
        t = frames / FPS + 0.5 * camera.readout_time  # the centre row's time
        keep = (t >= t_lo) & (t <= t_hi)
        frames, t = frames[keep], t[keep]
        if not len(t):
            continue
        pos, quat = _pose(race, t)
        pylons = _ordered_pylons(track, gate)
        for k, base_ne in enumerate(pylons):
            ends = np.array([[base_ne[0], base_ne[1], 0.0], [base_ne[0], base_ne[1], -gate.height]])
            cam = camera.to_camera(ends, pos, quat)  # (F, 2, 3)
            pix, ok = camera.project_camera(cam)
            inside = ok.all(axis=1) & np.all((pix >= MARGIN_PX - 0.5) & (pix <= np.array([camera.width, camera.height])
                                                                           - 0.5 - MARGIN_PX), axis=(1, 2))
            rng_h = np.linalg.norm((ends[0, :2] - pos[:, :2]), axis=1)
            for f in np.flatnonzero(inside & (rng_h > MIN_RANGE)):
                noisy = _noisy_pixels(pix[f], rng)
                rays, good = camera.bearings(noisy)
                if not good.all() or span(rays[0], rays[1]) > MAX_SPAN:
                    continue
                obs.append(PylonBearingObs(float(t[f]), int(frames[f]), gate.id, int(p["lap"]), k, rays[0], rays[1],
                                           ends[0], ends[1], 1.0))
    scales = pixel_scales(camera, np.array([o.base for o in obs]).reshape(-1, 3),
                          np.array([o.top for o in obs]).reshape(-1, 3))
    obs = [replace(o, rad_per_px=s, row_dt=np.zeros(2)) for o, s in zip(obs, scales, strict=True)]
    return bstage.bearings_frame(sorted(obs, key=lambda o: (o.time, o.pylon)), camera)


def _pose(race, t):
    truth = race.truth_highrate
    pos = np.stack([np.interp(t, truth["time"], truth[c]) for c in ("x_E", "y_E", "z_E")], axis=1)
    q = np.stack([np.interp(t, truth["time"], truth[c]) for c in ("e0", "e1", "e2", "e3")], axis=1)
    return pos, attitude.unit(q)


def _ordered_pylons(track, gate):
    """The gate's pylon bases (2, 2) north/east, left then right for the flight direction."""
    n = track.normal(gate.id)
    right = np.array([-n[1], n[0]])
    ne = np.asarray(gate.pylons, dtype=float)[:, :2]
    return ne[np.argsort(ne @ right)]


def _noisy_pixels(ends_px: np.ndarray, rng) -> np.ndarray:
    """The two ends' pixels (2, 2) with the detector's noise across and along the pylon's image axis."""
    u = ends_px[1] - ends_px[0]
    u /= max(np.linalg.norm(u), 1e-9)
    c = np.array([-u[1], u[0]])
    rho = bstage.RHO_CROSS
    z = rng.normal(size=3)
    cross = bstage.SIGMA_CROSS_PX * np.array([z[0], rho * z[0] + np.sqrt(1.0 - rho**2) * z[1]])
    along = bstage.SIGMA_ALONG_PX * rng.normal(size=2)
    return ends_px + cross[:, None] * c + along[:, None] * u

