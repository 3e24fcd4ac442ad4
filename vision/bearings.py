"""Per-frame bearings to identified pylons: every frame of an associated passage's pylon tracks.

The vision stage times a passage from a pair of pylon tracks (vision.pylon_tracks.GateTrack) and the
association names its gate and lap (vision.associate).  Each frame of those two tracks saw a known,
georeferenced pylon: this module turns them into bearing observations for the estimator, one per pylon
and frame: the camera-frame unit rays to the pylon's base and top ends.

The rays are the detector's own (vision.geometry.pylon_bearings): its level-frame azimuth of the pylon's
vertical line and the elevation tangents of its ends, rotated back into the camera frame with the same
attitude the stage used for that frame, so they carry the pixels' information only (the estimator has
its own attitude).  The 3-D points they see:

- symmetric pylons (solid, banded): the axis, base at (north, east, 0) and top at (north, east, -H);
- asymmetric cones timed from their inner edges (the passage window's ``inset`` > 0): the vertical inner
  edge, over the base circle's inner point, ``inset`` towards the gate centre, and the edge's azimuth.

Only whole pylons (base and top measured, not side-clipped) are used.  Time: the blob's centre row
(rolling shutter) as the stage stamps it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vision.geometry import View


@dataclass(frozen=True)
class PylonBearingObs:
    time: float  # [s] telemetry clock, the blob's centre row
    frame: int
    gate_id: str
    lap: int
    pylon: int  # 0 = left, 1 = right pylon of its gate (flight direction)
    base: np.ndarray  # (3,) unit ray, camera frame, to the base end
    top: np.ndarray  # (3,) unit ray, camera frame, to the top end
    base_ned: np.ndarray  # (3,) the point the base ray sees [m, NED]
    top_ned: np.ndarray  # (3,) the point the top ray sees
    confidence: float
    rad_per_px: np.ndarray = None  # (2, 2) [rad/px] angle of one pixel at (base, top) x (across, along the
    #                                pylon's image axis): the lens' local scale, for the pixel noise model


def _level_ray(azimuth: float, tan_el: float) -> np.ndarray:
    r = np.array([np.cos(azimuth), np.sin(azimuth), -tan_el])
    return r / np.linalg.norm(r)


def identified_bearings(candidates, slots, course, camera, attitude, frame_times: dict[int, float]) -> list[PylonBearingObs]:
    """Bearing observations of the associated passages (``slots[i]`` >= 0: index into ``course.sequence``)."""
    out = []
    for cand, slot in zip(candidates, slots, strict=True):
        if slot < 0 or attitude is None:
            continue
        lap, gid = course.sequence[slot]
        gate = course.gates[gid]
        inset = float(cand.window.inset)
        for pylon, track in enumerate((cand.gate.left, cand.gate.right)):
            ne = gate.pylons[pylon]
            side = 1 if pylon == 0 else -1  # the inner edge: the left pylon's at its higher azimuth
            if inset:
                inward = gate.centre - ne
                ne = ne + inset * inward / max(np.linalg.norm(inward), 1e-9)
            base_ned, top_ned = np.r_[ne, 0.0], np.r_[ne, -gate.height]
            for o in track.obs:
                if not (o.full_height and o.usable) or o.frame not in frame_times:
                    continue
                az = o.edge_azimuth if inset else o.azimuth
                if inset and o.edge_side != side or not np.isfinite(az):
                    continue
                view = View.from_attitude(camera, *attitude.at(frame_times[o.frame]))
                rays = np.stack([_level_ray(az, o.tan_base), _level_ray(az, o.tan_top)]) @ view.r_cn  # R^T ray
                out.append(PylonBearingObs(float(o.time), int(o.frame), gid, int(lap), pylon, rays[0], rays[1],
                                           base_ned, top_ned, float(o.confidence)))
    scales = pixel_scales(camera, np.array([b.base for b in out]), np.array([b.top for b in out]))
    out = [replace(b, rad_per_px=s) for b, s in zip(out, scales, strict=True)]
    return sorted(out, key=lambda b: (b.time, b.pylon))


def pixel_scales(camera, base: np.ndarray, top: np.ndarray) -> np.ndarray:
    """(n, 2, 2) angle [rad] of a one-pixel step at each end (base, top) across and along the pylon's image
    axis, through the lens model (pinhole: f / cos^2 radially, fisheye: ~ f; here exactly, by projection)."""
    n = len(base)
    if n == 0:
        return np.zeros((0, 2, 2))
    pix, _ = camera.project_camera(np.concatenate([base, top]))
    pb, pt = pix[:n], pix[n:]
    u = pt - pb
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-9)
    c = np.stack([-u[:, 1], u[:, 0]], axis=1)
    ends = np.stack([pb, pt], axis=1)  # (n, 2, 2)
    steps = np.stack([c, u], axis=1)  # (n, 2 directions, 2)
    a = ends[:, :, None, :] + 0.5 * steps[:, None, :, :]
    b = ends[:, :, None, :] - 0.5 * steps[:, None, :, :]
    ra, _ = camera.bearings(a.reshape(-1, 2))
    rb, _ = camera.bearings(b.reshape(-1, 2))
    ang = np.arccos(np.clip(np.sum(ra * rb, axis=1), -1.0, 1.0))
    return ang.reshape(n, 2, 2)
