"""What the camera adds to the scene: motion blur, sun glare, the canopy frame, vignetting, noise.

Everything that depends only on the lens is computed once per camera (:class:`Optics`).
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.sim.cockpit.scene import Environment
from vision.camera import Camera

CANOPY_FRAME = np.array([0.10, 0.10, 0.11], dtype=np.float32)  # BGR of the frame and struts
CANOPY_PAINT = np.array([0.12, 0.10, 0.78], dtype=np.float32)  # BGR: red paint on the bow's lower edge
CANOPY_PAINT_DEG = 0.5  # angular width of the painted edge
STRUT_WIDTH_DEG = 1.3  # angular width of a side strut
BLUR_MAX_SAMPLES = 8
BLUR_SPACING = 1.5  # px between the shifted copies averaged along a blur streak
BACKGROUND_DOWNSCALE = 2  # sky and ground resolution divisor
NOISE_FRAMES = 4  # sensor noise frames drawn once, one picked at random per frame


def pixel_rays(camera: Camera):
    """Unit camera-frame rays (H, W, 3) float32 of every pixel, their validity (H, W) and the
    local image scale in pixels per radian (H, W), from neighbouring pixels' rays."""
    h, w = camera.height, camera.width
    rays, ok = camera.bearings(camera.pixel_grid().reshape(-1, 2))
    rays[~ok] = [0.0, 0.0, 1.0]
    r = rays.reshape(h, w, 3)
    dx = np.arccos(np.clip(np.sum(r[:, 1:] * r[:, :-1], axis=-1), -1, 1))
    dy = np.arccos(np.clip(np.sum(r[1:] * r[:-1], axis=-1), -1, 1))
    dx = np.concatenate([dx, dx[:, -1:]], axis=1)
    dy = np.concatenate([dy, dy[-1:]], axis=0)
    ppr = (1.0 / np.maximum(np.sqrt(dx * dy), 1e-9)).astype(np.float32)
    return r.astype(np.float32), ok.reshape(h, w), ppr


class Optics:
    """Per-camera constants: pixel rays, pixels per radian, rotational flow fields, canopy mask."""

    def __init__(self, camera: Camera, env: Environment):
        self.camera = camera
        self.env = env
        h, w = camera.height, camera.width
        grid = camera.pixel_grid()
        self.rays_cam, self.valid, self.ppr = pixel_rays(camera)
        self.flow = self._rotation_flow(grid)
        self.flow_bound = [float(np.sqrt(np.max(np.sum(f * f, axis=-1)))) for f in self.flow]
        # sky and ground are smooth: they are rendered at half resolution and upsampled
        small = (max(2, w // BACKGROUND_DOWNSCALE), max(2, h // BACKGROUND_DOWNSCALE))
        self.background_camera = camera.resized(small)
        self.bg_rays_cam, _, self.bg_ppr = pixel_rays(self.background_camera)
        if env.canopy:
            self.canopy_alpha, canopy_colour = self._canopy()
        else:
            self.canopy_alpha, canopy_colour = np.zeros((h, w), np.float32), np.zeros((h, w, 3), np.float32)
        theta = np.arccos(np.clip(self.rays_cam[..., 2], -1, 1))
        edge = max(float(theta[self.valid].max()), 1e-6)
        vignette = (1.0 - env.vignetting * (theta / edge) ** 2) * self.valid
        # finish(): out = scene * gain + offset + noise, with the canopy frame folded in
        a = self.canopy_alpha[..., None]
        self.gain = np.ascontiguousarray(255.0 * vignette[..., None] * (1.0 - a), dtype=np.float32)
        self.offset = np.ascontiguousarray(255.0 * vignette[..., None] * a * canopy_colour, dtype=np.float32)
        rng = np.random.default_rng(env.seed + 1)
        # canopy colour + sensor noise, a few frames to pick from at random
        self.noise = [
            self.offset + rng.normal(0.0, env.noise_dn, (h, w, 3)).astype(np.float32) for _ in range(NOISE_FRAMES)
        ]
        self._rng = np.random.default_rng(env.seed + 2)
        gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        self.grid = np.dstack([gx, gy])

    def _rotation_flow(self, grid, eps=1e-4):
        """Image motion [px/rad] of the scene for a unit camera rotation about its x, y, z axes."""
        flows = []
        for axis in np.eye(3):
            # scene directions seen by a camera rotated by eps about axis: b - eps axis x b
            b = self.rays_cam.astype(float)
            moved = b - eps * np.cross(axis, b)
            pix, ok = self.camera.project_camera(moved)
            f = (pix - grid) / eps
            f[~(ok & self.valid)] = 0.0
            flows.append(f.astype(np.float32))
        return np.stack(flows)  # (3, H, W, 2)

    def _canopy(self):
        """The canopy bow across the top, with a red-painted lower edge, and two slanted side
        struts, anti-aliased: coverage (H, W) and BGR colour (H, W, 3).  The red paint is a
        static distractor for a pylon colour threshold, as a painted canopy frame is."""
        r = self.rays_cam
        az = np.degrees(np.arctan2(r[..., 0], r[..., 2]))
        el = np.degrees(np.arctan2(-r[..., 1], np.hypot(r[..., 0], r[..., 2])))
        px_per_deg = self.ppr * np.pi / 180.0
        top = float(el[self.valid].max())
        bow = el - top + 1.2 + 3.0 * (az / 60.0) ** 2  # a band 1.2 deg deep at the centre, deeper at the sides
        frame = np.clip(0.5 + bow * px_per_deg, 0, 1)
        painted = np.clip(0.5 + (bow + CANOPY_PAINT_DEG) * px_per_deg, 0, 1)  # the bow and its red edge
        half_w = STRUT_WIDTH_DEG / 2
        for side in (-1.0, 1.0):
            # strut centre line: azimuth 38 deg at the top edge to 62 deg at the bottom edge
            centre = side * (50.0 - 0.45 * el)
            dist = np.abs(az - centre) * np.cos(np.radians(el)) - half_w
            frame = np.maximum(frame, np.clip(0.5 - dist * px_per_deg, 0, 1))
        alpha = np.maximum(frame, painted)
        red = np.clip(alpha - frame, 0, 1)[..., None]  # coverage by the paint only
        colour = np.where(alpha[..., None] > 0, (red * CANOPY_PAINT + frame[..., None] * CANOPY_FRAME), 0.0)
        colour /= np.maximum(alpha, 1e-6)[..., None]
        return alpha.astype(np.float32), colour.astype(np.float32)

    # ------------------------------------------------------------------ per frame
    def motion_blur(self, image, rates_body):
        """Average the image along the rotational flow of one exposure (body rates [rad/s]).

        The scene's image motion for a small camera rotation is linear in the rotation vector:
        flow = sum_i angle_i * flow_i with the per-axis fields precomputed at unit rate."""
        rates_cam = self.camera.rotation.T @ np.asarray(rates_body, dtype=float)
        angle = rates_cam * self.env.exposure_s  # rad turned during the exposure, camera axes
        length = float(np.abs(angle) @ self.flow_bound)  # bound of the longest streak [px]
        if length < 0.75:
            return image
        flow = cv2.addWeighted(self.flow[0], float(angle[0]), self.flow[1], float(angle[1]), 0.0)
        flow = cv2.scaleAdd(self.flow[2], float(angle[2]), flow)
        n = int(min(BLUR_MAX_SAMPLES, np.ceil(length / BLUR_SPACING) + 1))
        acc = None
        for s in np.linspace(-0.5, 0.5, n):
            shifted = cv2.remap(
                image, cv2.scaleAdd(flow, float(s), self.grid), None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
            )
            acc = shifted if acc is None else cv2.add(acc, shifted, acc)
        return cv2.multiply(acc, (1.0 / n, 1.0 / n, 1.0 / n, 0.0))

    def glare(self, image, sun_cam):
        """Veiling glare and flare ghosts when the sun (unit direction ``sun_cam``, camera frame) is
        near or inside the field of view."""
        if not self.env.glare or self.env.direct <= 0:
            return image
        cam = self.camera
        sun_c = sun_cam
        off_axis = np.degrees(np.arccos(np.clip(sun_c[2], -1, 1)))
        half_fov = np.degrees(cam.max_field_angle)
        strength = float(np.clip(1.0 - (off_axis - 40.0) / 40.0, 0.0, 1.0)) if sun_c[2] > 0 else 0.0
        strength *= self.env.direct * self.env.brightness
        if strength <= 0:
            return image
        image = image + (0.10 * strength) * np.array([0.85, 0.93, 1.0], np.float32)  # veiling glare
        pix, ok = cam.project_camera(sun_c[None])
        if ok[0] and off_axis < half_fov:
            h, w = image.shape[:2]
            sx, sy = pix[0]
            cx, cy = (w - 1) / 2, (h - 1) / 2
            overlay = np.zeros_like(image)
            for frac, radius, gain in ((0.4, 0.05, 0.10), (-0.3, 0.09, 0.07), (-0.8, 0.03, 0.14), (-1.2, 0.12, 0.05)):
                gx, gy = cx + (sx - cx) * frac, cy + (sy - cy) * frac
                cv2.circle(
                    overlay,
                    (int(gx), int(gy)),
                    max(2, int(radius * w)),
                    (0.55 * gain, 0.85 * gain, gain),
                    -1,
                    cv2.LINE_AA,
                )
            overlay = cv2.GaussianBlur(overlay, (0, 0), max(1.0, 0.004 * w))
            # streak: a horizontal bloom through the sun
            streak = np.zeros(image.shape[:2], np.float32)
            if 0 <= sy < h:
                streak[int(sy)] = 0.35 * np.exp(-np.abs(np.arange(w) - sx) / (0.25 * w))
                streak = cv2.GaussianBlur(streak, (0, 0), max(1.0, 0.003 * w))
            image = image + strength * (overlay + streak[..., None])
        return image

    def finish(self, image):
        """Canopy frame, vignetting, sensor noise, quantisation -> uint8 BGR."""
        out = cv2.multiply(image, self.gain)
        out = cv2.add(out, self.noise[int(self._rng.integers(len(self.noise)))], out)
        return cv2.convertScaleAbs(out)  # saturating round to uint8 (values are >= 0 here)
