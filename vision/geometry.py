"""Pixels -> directions in a level frame, through the camera model and the attitude.

A pylon is a vertical line: every one of its pixels has the same azimuth in a level
frame (roll and pitch removed), whatever its height, so its bearing is measured on
all its contour points.  The elevations of its top and base give the range from its
known height: ``tan(el_top) - tan(el_base) = H / d``.

With telemetry the attitude is the AHRS's (roll, pitch, yaw: azimuths are then true,
from north).  Without telemetry, the roll is estimated from the pylons themselves
(:func:`estimate_roll`: they are vertical), pitch is taken as level and the heading
as 0, so azimuths are relative to the aircraft's nose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vision.detect import Blob


def rotation_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R_B^NED of aerospace Euler angles (z-y-x, Beard & McLain) [rad]."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
            [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
            [-sp, sr * cp, cr * cp],
        ]
    )


@dataclass(frozen=True)
class View:
    """The camera at one instant: camera-frame -> level/NED rotation."""

    camera: object  # vision.camera.Camera
    r_cn: np.ndarray  # (3, 3) camera -> NED (or -> level frame with heading 0 when yaw unknown)

    @classmethod
    def from_attitude(cls, camera, roll: float, pitch: float, yaw: float) -> View:
        return cls(camera, rotation_from_euler(roll, pitch, yaw) @ camera.rotation)

    def rays(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit rays (n, 3) in NED for pixels (n, 2), and the valid mask."""
        b, ok = self.camera.bearings(pixels)
        return b @ self.r_cn.T, ok

    def vertical_at(self, pixels: np.ndarray) -> np.ndarray:
        """Unit image direction (n, 2) of the world 'down' at each pixel (n, 2)."""
        b, ok = self.camera.bearings(pixels)
        down = self.r_cn.T @ np.array([0.0, 0.0, 1.0])  # world down in camera axes
        b = np.where(ok[:, None], b, np.array([0.0, 0.0, 1.0]))
        # a point on the ray and one slightly below it (in the world), both in front of the camera
        p0, _ = self.camera.project_camera(b)
        p1, _ = self.camera.project_camera(b + 1e-3 * down)
        d = p1 - p0
        n = np.linalg.norm(d, axis=1, keepdims=True)
        return d / np.where(n > 0, n, 1.0)


@dataclass(frozen=True)
class PylonBearing:
    azimuth: float  # [rad] level-frame azimuth of the pylon's vertical line (from north, or from the nose)
    tan_top: float  # tan of the highest visible elevation
    tan_base: float  # tan of the lowest visible elevation
    full_height: bool  # top and base both in the image: range = H / (tan_top - tan_base)
    usable: bool  # bearing unbiased (not cut by the image edge along its side, rays valid)

    def range_from_height(self, height: float) -> float:
        """Horizontal distance [m] from the angular height (an upper bound when not full_height)."""
        return height / max(self.tan_top - self.tan_base, 1e-9)


def pylon_bearings(blobs: list[Blob], view: View) -> list[PylonBearing]:
    """Bearings of many blobs with one back-projection of all their centre-line points.

    The azimuth is the mean over the blob's centre line (points on the pylon's axis, which the lens
    may curve); the elevations of its ends give the angular height."""
    if not blobs:
        return []
    counts = [len(b.centre_line) for b in blobs]
    rays, ok = view.rays(np.concatenate([b.centre_line for b in blobs]))
    az_all = np.arctan2(rays[:, 1], rays[:, 0])
    tan_all = -rays[:, 2] / np.hypot(rays[:, 0], rays[:, 1])
    out = []
    start = 0
    for blob, n in zip(blobs, counts, strict=True):
        sl = slice(start, start + n)
        start += n
        good = ok[sl]
        if not good.any():
            out.append(PylonBearing(np.nan, np.nan, np.nan, False, False))
            continue
        az, tan_el = az_all[sl][good], tan_all[sl][good]
        rel = np.angle(np.exp(1j * (az - az[0])))  # unwrap about one point: a pylon spans far less than pi
        azimuth = float(np.angle(np.exp(1j * (az[0] + rel.mean()))))
        out.append(
            PylonBearing(azimuth, float(tan_el.max()), float(tan_el.min()), not blob.touches_border,
                         (not blob.side_clipped) and bool(good.all()))
        )
    return out


def estimate_roll(blobs: list[Blob], camera, prior: float | None = None, window: float = np.radians(45.0)) -> float:
    """Roll [rad] that makes the elongated blobs vertical (pitch level): the attitude-free fallback.

    Cost = sum over blobs of length * sin^2(axis, image vertical), with the base (wider end) pointing
    down when the blob is visibly tapered; searched on a 1 deg grid (within ``window`` of ``prior``).
    """
    if not blobs:
        return 0.0 if prior is None else prior
    centres = np.array([b.centre for b in blobs])
    axes = np.array([b.axis for b in blobs])
    wide = np.array([b.wide_end for b in blobs])
    weight = np.array([b.length for b in blobs])
    tapered = np.array([b.taper > 1.3 for b in blobs])
    if prior is None:
        grid = np.radians(np.arange(-180.0, 180.0, 1.0))
    else:
        grid = prior + np.radians(np.arange(-np.degrees(window), np.degrees(window) + 0.5, 1.0))
    b, ok = camera.bearings(centres)
    b = np.where(ok[:, None], b, np.array([0.0, 0.0, 1.0]))
    p0, _ = camera.project_camera(b)
    r_cn = np.stack([rotation_from_euler(float(phi), 0.0, 0.0) @ camera.rotation for phi in grid])
    down = r_cn[:, 2, :]  # world down in camera axes, (G, 3): row 2 of R_cn = R_cn^T [0 0 1]
    p1, _ = camera.project_camera(b[None, :, :] + 1e-3 * down[:, None, :])  # (G, n, 2)
    vert = p1 - p0[None]
    vert /= np.maximum(np.linalg.norm(vert, axis=2, keepdims=True), 1e-12)
    c = np.sum(axes[None] * vert, axis=2)
    cost = np.sum(weight * (1.0 - c**2), axis=1)
    cost += np.sum(weight * tapered * (np.sum(wide[None] * vert, axis=2) < 0), axis=1)  # base must be down
    return float(np.angle(np.exp(1j * grid[int(np.argmin(cost))])))
