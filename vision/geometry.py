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
from functools import cached_property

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


@dataclass(frozen=True, eq=False)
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

    @cached_property
    def _vertical_field(self):
        grid, rays, step = _grid_rays(self.camera)
        down = self.r_cn.T @ np.array([0.0, 0.0, 1.0])  # world down in camera axes
        p1, _ = self.camera.project_camera(rays + 1e-3 * down)
        d = p1 - grid
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        return d, step

    def vertical_at(self, pixels: np.ndarray) -> np.ndarray:
        """Unit image direction (n, 2) of the world 'down' at each pixel (n, 2), from a grid of the
        image (the field is smooth: one projection per grid node and frame, nearest node per pixel)."""
        d, step = self._vertical_field
        gh, gw = _grid_shape(self.camera, step)
        pix = np.asarray(pixels, dtype=float).reshape(-1, 2)
        ix = np.clip(np.round(pix[:, 0] / step).astype(int), 0, gw - 1)
        iy = np.clip(np.round(pix[:, 1] / step).astype(int), 0, gh - 1)
        return d[iy * gw + ix]


GRID_STEP = 32  # [px] spacing of the nodes where the image of the vertical is computed
_GRID_CACHE: dict[int, tuple] = {}


def _grid_shape(camera, step):
    return len(range(0, camera.height + step, step)), len(range(0, camera.width + step, step))


def _grid_rays(camera):
    """Pixel nodes (n, 2) every GRID_STEP px and their camera-frame rays, cached per camera."""
    key = id(camera)
    if key not in _GRID_CACHE:
        step = GRID_STEP
        gh, gw = _grid_shape(camera, step)
        u, v = np.meshgrid(np.arange(gw) * float(step), np.arange(gh) * float(step))
        grid = np.stack([np.minimum(u, camera.width - 1), np.minimum(v, camera.height - 1)], axis=-1).reshape(-1, 2)
        rays, ok = camera.bearings(grid)
        rays = np.where(ok[:, None], rays, np.array([0.0, 0.0, 1.0]))
        p0, _ = camera.project_camera(rays)
        grid = np.where(ok[:, None], p0, grid)  # nodes outside the lens' field: any direction will do
        _GRID_CACHE.clear()
        _GRID_CACHE[key] = (grid, rays, step, camera)  # keep the camera alive while its id is the key
    grid, rays, step, _ = _GRID_CACHE[key]
    return grid, rays, step


@dataclass(frozen=True)
class PylonBearing:
    azimuth: float  # [rad] level-frame azimuth of the pylon's vertical line (from north, or from the nose)
    tan_top: float  # tan of the highest visible elevation
    tan_base: float  # tan of the lowest visible elevation
    full_height: bool  # top and base both in the image: range = H / (tan_top - tan_base)
    usable: bool  # bearing unbiased (not cut by the image edge along its side, rays valid)
    tan_mid: float = 0.0  # mean elevation tangent of the centre-line points the azimuth is the mean of
    lean: float = 0.0  # d azimuth / d tan(elevation) along the centre line [rad]: the axis' lean (see below)
    end_rays: np.ndarray | None = None  # (2, 3) camera-frame unit rays to the base and top ends on the axis

    def range_from_height(self, height: float) -> float:
        """Horizontal distance [m] from the angular height (an upper bound when not full_height)."""
        return height / max(self.tan_top - self.tan_base, 1e-9)


def pylon_bearings(blobs: list[Blob], view: View, bins: int = 12) -> list[PylonBearing]:
    """Bearings of many blobs with one back-projection of all their centre-line points.

    The azimuth is the mean over the blob's centre line (points on the pylon's axis, which the lens
    may curve); the elevations of its ends give the angular height; the slope of azimuth against the
    elevation tangent along the centre line, the axis' lean (:func:`_lean`)."""
    if not blobs:
        return []
    # the ends of the pylon: at their edges' 50 % points (vision.ends), else its outermost points along the
    # axis half a pixel out (the centre line's points are bin midpoints, half a bin short of each end)
    ends = []
    for b in blobs:
        if b.ends is not None:
            ends.append(np.asarray(b.ends, dtype=float))
            continue
        s = (b.points - b.centre) @ b.axis
        ends.append(b.centre + np.outer([s.min() - 0.5, s.max() + 0.5], b.axis))
    lines = [np.concatenate([b.centre_line, e]) for b, e in zip(blobs, ends, strict=True)]
    counts = [len(x) for x in lines]
    rays, ok = view.rays(np.concatenate(lines))
    az_all = np.arctan2(rays[:, 1], rays[:, 0])
    tan_all = -rays[:, 2] / np.hypot(rays[:, 0], rays[:, 1])
    bounds = np.cumsum([0, *counts])
    out = []
    for i, blob in enumerate(blobs):
        sl = slice(bounds[i], bounds[i + 1])
        good = ok[sl]
        if not good.any():
            out.append(PylonBearing(np.nan, np.nan, np.nan, False, False))
            continue
        az, tan_el = az_all[sl][:-2][good[:-2]], tan_all[sl][good]
        if az.size == 0:
            out.append(PylonBearing(np.nan, np.nan, np.nan, False, False))
            continue
        azimuth = _mean_azimuth(az)
        tan_c = tan_all[sl][:-2][good[:-2]]
        tan_mid, lean = float(tan_c.mean()), _lean(az, tan_c)
        line, ends_ray = rays[sl][:-2][good[:-2]], rays[sl][-2:]
        if tan_all[sl][-1] < tan_all[sl][-2]:
            ends_ray = ends_ray[::-1]  # base (the lower elevation) first
        end_rays = None
        if good[-2:].all() and len(line) >= 2:
            to_cam = view.r_cn  # rays are NED (view.rays): back to the camera frame, the same rotation
            end_rays = _on_plane(ends_ray, line) @ to_cam
        out.append(
            PylonBearing(azimuth, float(tan_el.max()), float(tan_el.min()), not blob.touches_border,
                         (not blob.side_clipped) and bool(good.all()), tan_mid, lean, end_rays)
        )
    return out


def _on_plane(ends: np.ndarray, line: np.ndarray) -> np.ndarray:
    """The end rays (2, 3) moved onto the plane through the camera centre that best holds the rays ``line``
    (k, 3) of a straight 3-D line (the pylon's axis or edge; a plane for any lens, where its image curves):
    the line's across position from all its points, the ends' along position from the outline."""
    n = np.linalg.svd(line, full_matrices=False)[2][-1]
    on = ends - np.outer(ends @ n, n)
    return on / np.linalg.norm(on, axis=1, keepdims=True)


def _lean(az: np.ndarray, tan_el: np.ndarray) -> float:
    """Least-squares slope of azimuth against the elevation tangent along a centre line [rad].

    A pylon whose axis leans - the asymmetric cone's axis runs from the base circle's centre to the top
    circle's, inward by (base radius - top radius) over the height - has its axis point at height z at
    A + z L (L: horizontal lean per metre of height).  From a camera at height h and horizontal distance D
    the point's elevation tangent is (z - h) / D and its azimuth moves by z (L . perp) / D: the slope
    d az / d tan(el) is L . perp (perp: the horizontal normal of the line of sight), whatever the range.
    Zero for a vertical pylon; too few points or no spread in elevation: 0 (no lean measured)."""
    if az.size < 3:
        return 0.0
    x = tan_el - tan_el.mean()
    sxx = float(x @ x)
    if not sxx > 0.0:
        return 0.0
    rel = np.angle(np.exp(1j * (az - az[0])))
    return float(x @ (rel - rel.mean()) / sxx)


def _mean_azimuth(az: np.ndarray) -> float:
    rel = np.angle(np.exp(1j * (az - az[0])))  # unwrap about one point: a pylon spans far less than pi
    return float(np.angle(np.exp(1j * (az[0] + rel.mean()))))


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
