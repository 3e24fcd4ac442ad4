"""Pylons drawn by casting each pixel's ray against the tapered cone, with analytic coverage.

For a pixel ray c + t b and a vertical pylon axis through a, the closest horizontal
approach t* = -(o . b_h) / |b_h|^2 (o = c_h - a_h) gives the miss distance m, the height
d* of the ray there and the range t*.  The pylon covers the pixel by the overlap of the
pixel (1 px wide, at m * ppr / t* px from the axis) with the cone's half-width
r(d*) * ppr / t* px, and likewise for its top; ppr is the lens' local pixels per radian.
This is exact anti-aliasing for thin far pylons and crisp edges for near ones, and it
handles any lens because the rays come from the camera model.  Near-plane clipping is
implicit (t* > 0), and compositing runs far to near.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.sim.cockpit.scene import Environment, Pylons
from pipeline.sim.cockpit.sky import haze, sun_light
from vision.camera import Camera

AZIMUTHS = 16  # outline samples around the cone for its image bounding box
FACE_H, FACE_W = 24, 7  # samples on the camera-facing half for the visible fraction
PAINT_STEPS = 512
BOX_COVERAGE = 0.25  # a pixel belongs to a pylon's truth box when the pylon covers this much of it
COARSE_STEP = 8  # px: grid of the search for pylons that straddle the lens' field boundary


def _coverage(centre_px, half_px):
    """Length of [centre - 0.5, centre + 0.5] inside [-half, half] (pixel units)."""
    return np.clip(np.minimum(centre_px + 0.5, half_px) - np.maximum(centre_px - 0.5, -half_px), 0.0, 1.0)


def outline_points(pylons: Pylons, k: int, env: Environment) -> np.ndarray:
    """Points (AZIMUTHS * 5, 3) NED on the cone surface of pylon k: its image bounding box."""
    style = env.pylon_style
    frac = np.linspace(0.0, 1.0, 5)
    az = np.linspace(0.0, 2 * np.pi, AZIMUTHS, endpoint=False)
    r = style.radius(frac)[:, None]
    pts = np.stack(
        [r * np.cos(az), r * np.sin(az), -pylons.height[k] * frac[:, None] * np.ones_like(az)], axis=-1
    )
    pts[..., :2] += style.axis_shift(frac)[:, None, None] * pylons.inward[k]
    return pts.reshape(-1, 3) + pylons.base_ned[k]


def face_points(pylons: Pylons, k: int, centre_ned: np.ndarray, env: Environment) -> np.ndarray:
    """Grid (FACE_H * FACE_W, 3) over the half of pylon k facing the camera, inset from the silhouette."""
    style = env.pylon_style
    base = pylons.base_ned[k]
    toward = centre_ned[:2] - base[:2]
    heading = np.arctan2(toward[1], toward[0])
    frac = (np.arange(FACE_H) + 0.5) / FACE_H
    az = heading + np.radians(np.linspace(-60.0, 60.0, FACE_W))
    r = style.radius(frac)[:, None]
    pts = np.stack(
        [r * np.cos(az), r * np.sin(az), -pylons.height[k] * frac[:, None] * np.ones_like(az)], axis=-1
    )
    pts[..., :2] += style.axis_shift(frac)[:, None, None] * pylons.inward[k]
    return pts.reshape(-1, 3) + base


def _cone_hits(b, scale, o, down0, height, style, margin_px=0.0, inward=None):
    """Coverage of pixels with NED rays ``b`` (..., 3) by one cone (axis offset ``o`` = camera minus
    base, north/east; camera down ``down0``); widened by ``margin_px`` for coarse searches.  An
    asymmetric cone's axis leans towards ``inward`` (unit north/east): the closest approach is found
    against the axis at mid-height, then twice against the axis at the height reached."""
    bh = b[..., :2]
    bb = np.maximum(bh[..., 0] * bh[..., 0] + bh[..., 1] * bh[..., 1], np.float32(1e-12))
    oo = o if not style.asymmetric else o - np.float32(style.axis_shift(0.5)) * inward
    t = -(bh[..., 0] * oo[0] + bh[..., 1] * oo[1]) / bb  # closest horizontal approach
    v = oo + t[..., None] * bh
    depth = down0 + t * b[..., 2]
    frac = depth * np.float32(-1.0 / height)
    for _ in range(2 if style.asymmetric else 0):
        op = o - style.axis_shift(frac).astype(np.float32)[..., None] * inward  # camera minus axis at that height
        t = -(bh[..., 0] * op[..., 0] + bh[..., 1] * op[..., 1]) / bb
        v = op + t[..., None] * bh
        depth = down0 + t * b[..., 2]
        frac = depth * np.float32(-1.0 / height)
    m = np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])
    r = style.radius(frac).astype(np.float32)
    front = t > 0.5
    tt = np.where(front, t, np.float32(1.0))
    px = scale / tt  # pixels per metre at that range
    nb = np.sqrt(bb)
    cov = _coverage(m * px, r * px + margin_px)
    cov *= np.clip(0.5 + margin_px - (-height - depth) * nb * px, 0.0, 1.0)  # top edge
    cov *= np.clip(0.5 + margin_px - depth * nb * px, 0.0, 1.0)  # base at the water
    alpha = np.where(front, cov, np.float32(0.0)).astype(np.float32)
    return alpha, tt, v, m, r, bh, nb, frac


def _window(pix, ok, rays_cam, r_cn, ppr, o, down0, height, style, shape, inward=None):
    """Pixel window (y0, y1, x0, x1) that holds the pylon whose outline projects to ``pix``
    (valid where ``ok``), or None."""
    h_img, w_img = shape
    if not ok.any():
        return None
    if ok.all():
        x0, y0 = np.floor(pix.min(axis=0) - 2).astype(int)
        x1, y1 = np.ceil(pix.max(axis=0) + 2).astype(int)
    else:
        # straddles the field boundary, where its outline samples do not bound it: search a
        # coarse grid of pixels with the cone widened by one coarse step, then refine there
        step = COARSE_STEP
        b = cv2.transform(np.ascontiguousarray(rays_cam[::step, ::step]), r_cn)
        alpha = _cone_hits(b, ppr[::step, ::step], o, down0, height, style, 1.5 * step, inward)[0]
        rows, cols = np.nonzero(alpha > 0)
        if rows.size == 0:
            return None
        x0, x1 = cols.min() * step - step, cols.max() * step + 2 * step
        y0, y1 = rows.min() * step - step, rows.max() * step + 2 * step
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w_img), min(y1, h_img)
    if x1 <= x0 or y1 <= y0:
        return None
    return int(y0), int(y1), int(x0), int(x1)


def draw_pylons(
    image, id_buffer, rays_cam, r_cn, ppr, centre, camera: Camera, pylons: Pylons, env: Environment, row0: int = 0
):
    """Composite every pylon into ``image`` (H, W, 3) float32, far to near; mark the front-most
    pylon of every pixel it covers by half or more in ``id_buffer`` (H, W) int16 (-1 = none).

    ``rays_cam`` (H, W, 3) unit camera-frame rays of the pixels, ``r_cn`` (3, 3) the camera ->
    NED rotation, ``ppr`` (H, W) pixels per radian, ``centre`` the camera centre NED.  The arrays
    may be a band of image rows starting at ``row0`` (a rolling shutter renders each band from its
    own pose); windows are then relative to the band.
    Returns {pylon: ((y0, y1, x0, x1), mask of the window's pixels it covers >= BOX_COVERAGE)}."""
    if len(pylons) == 0:
        return {}
    style = env.pylon_style
    light = sun_light(env)
    sun_h = (env.sun_ned[:2] / max(np.linalg.norm(env.sun_ned[:2]), 1e-9)).astype(np.float32)
    horizontal = np.linalg.norm(pylons.base_ned[:, :2] - centre[:2], axis=1)
    outline = np.stack([outline_points(pylons, k, env) for k in range(len(pylons))])  # (k, n, 3)
    pix, ok = camera.project_camera((outline - centre) @ r_cn)
    pix[..., 1] -= row0
    down0 = np.float32(centre[2])
    paints = {c: style.paint_table(c, PAINT_STEPS) for c in set(pylons.colour)}
    r32 = r_cn.astype(np.float32)
    windows = {}
    for k in np.argsort(-horizontal):  # far to near
        o = (centre[:2] - pylons.base_ned[k, :2]).astype(np.float32)
        height = float(pylons.height[k])
        inward = pylons.inward[k].astype(np.float32)
        box = _window(pix[k], ok[k], rays_cam, r32, ppr, o, down0, height, style, image.shape[:2], inward)
        if box is None:
            continue
        y0, y1, x0, x1 = box
        win = (slice(y0, y1), slice(x0, x1))
        b = cv2.transform(rays_cam[win], r32)  # NED rays of the window
        alpha, tt, v, m, r, bh, nb, frac = _cone_hits(b, ppr[win], o, down0, height, style, 0.0, inward)
        if not np.any(alpha > 0):
            continue
        # paint at the height, Lambert shading with the front surface's normal
        col = paints[pylons.colour[k]][np.clip((frac * (PAINT_STEPS - 1)).astype(int), 0, PAINT_STEPS - 1)]
        inside = np.sqrt(np.maximum(r * r - m * m, 0.0))
        normal = v - (inside / nb)[..., None] * bh
        normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-9)
        lambert = np.clip(normal @ sun_h, 0.0, 1.0)
        shade = env.brightness * env.ambient + (0.6 * env.direct) * lambert[..., None] * light  # (.., 3) BGR
        col = haze(col * shade.astype(np.float32), tt, env)
        a = alpha[..., None]
        image[win] = image[win] * (1.0 - a) + col * a
        id_buffer[win][alpha >= 0.5] = k
        windows[int(k)] = (box, alpha >= BOX_COVERAGE)
    return windows


def merge_windows(bands) -> dict:
    """Windows of the row bands of one frame [(row0, windows of draw_pylons)] as whole-image windows."""
    boxes: dict[int, list] = {}
    for row0, windows in bands:
        for k, ((y0, y1, x0, x1), mask) in windows.items():
            boxes.setdefault(k, []).append((y0 + row0, y1 + row0, x0, x1, mask))
    out = {}
    for k, parts in boxes.items():
        y0, y1 = min(p[0] for p in parts), max(p[1] for p in parts)
        x0, x1 = min(p[2] for p in parts), max(p[3] for p in parts)
        mask = np.zeros((y1 - y0, x1 - x0), dtype=bool)
        for a0, a1, b0, b1, m in parts:
            mask[a0 - y0 : a1 - y0, b0 - x0 : b1 - x0] |= m
        out[k] = ((y0, y1, x0, x1), mask)
    return out


def pylon_truth(id_buffer, canopy_alpha, windows, centre, r_cn, camera: Camera, pylons: Pylons, env: Environment):
    """Per visible pylon: (k, x0, y0, x1, y1, visible, distance).  The box bounds the pixels the
    pylon covers by BOX_COVERAGE or more and no nearer pylon covers by half (pixel edges:
    x0 = first column - 0.5), so that thin far pylons keep their height; ``visible`` is the fraction of
    the pylon's camera-facing surface inside the image, not hidden by a nearer pylon nor by the
    canopy frame; ``distance`` the horizontal range from the camera to the pylon axis [m]."""
    rows = []
    h_img, w_img = id_buffer.shape
    ranges = np.linalg.norm(pylons.base_ned[:, :2] - centre[:2], axis=1)
    for k, ((y0, y1, x0, x1), covered) in windows.items():
        front = id_buffer[y0:y1, x0:x1]
        nearer = (front >= 0) & (front != k) & (ranges[np.maximum(front, 0)] < ranges[k])
        mask = covered & ~nearer
        if not mask.any():
            continue
        ys = np.nonzero(mask.any(axis=1))[0]
        xs = np.nonzero(mask.any(axis=0))[0]
        box = (x0 + xs[0] - 0.5, y0 + ys[0] - 0.5, x0 + xs[-1] + 0.5, y0 + ys[-1] + 0.5)
        pix, ok = camera.project_camera((face_points(pylons, k, centre, env) - centre) @ r_cn)
        col = np.round(pix[:, 0]).astype(int)
        row = np.round(pix[:, 1]).astype(int)
        ok &= (col >= 0) & (col < w_img) & (row >= 0) & (row < h_img)
        front = id_buffer[row[ok], col[ok]]
        # hidden only by a nearer pylon (pixels of farther ones, or none, show this one's surface)
        hidden = (front >= 0) & (front != k) & (ranges[np.maximum(front, 0)] < ranges[k])
        seen = np.zeros(len(pix), dtype=bool)
        seen[ok] = ~hidden & (canopy_alpha[row[ok], col[ok]] < 0.5)
        distance = float(np.linalg.norm(pylons.base_ned[k, :2] - centre[:2]))
        rows.append((k, *box, float(seen.mean()), distance))
    return rows
