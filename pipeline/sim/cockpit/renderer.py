"""Synthetic cockpit video from truth poses: the renderer core (arrays in, images out).

Per frame: rotate the camera's per-pixel rays to NED (one matmul), colour the sky by
elevation, intersect the other rays with the ground plane and sample the venue's
texture there, add haze by distance, cast the pylons, then the camera's own effects
(motion blur from the body rates, sun glare, canopy frame, vignetting, noise).
The truth of each frame is every visible pylon's pixel box and visible fraction.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.sim.cockpit.ground import GroundSampler, ground_levels
from pipeline.sim.cockpit.optics import Optics
from pipeline.sim.cockpit.pylons import draw_pylons, merge_windows, pylon_truth
from pipeline.sim.cockpit.scene import Environment, Pylons
from pipeline.sim.cockpit.sky import Sky, horizon_haze, sun_light
from vision.camera import Camera

SHUTTER_BANDS = 24  # row bands of a rolling-shutter frame, each drawn from its own pose (30 rows at 720)
MIN_DOWN = 1e-4  # rays closer to the horizon than this are sky (the ground there is all haze)
TRUTH_COLUMNS = ("pylon", "gate_id", "index", "x0", "y0", "x1", "y1", "visible", "distance")


@dataclass
class Frame:
    image: np.ndarray  # (H, W, 3) uint8 BGR
    truth: list[tuple]  # (pylon k, gate_id, index in gate, x0, y0, x1, y1, visible, distance)


class Renderer:
    """Renders the scene of ``pylons`` in ``env`` through ``camera`` from aircraft poses."""

    def __init__(self, camera: Camera, pylons: Pylons, env: Environment | None = None):
        self.camera = camera
        self.pylons = pylons
        self.env = env or Environment()
        self.optics = Optics(camera, self.env)
        self.ground = GroundSampler(ground_levels(self.env))
        self.sky = Sky(self.env)
        self.light = sun_light(self.env)
        self._sun = self.env.sun_ned.astype(np.float32)
        # specular direction: rays reflected in the horizontal water surface, dotted with the sun
        self._glint = np.array([[self._sun[0], self._sun[1], -self._sun[2]]], dtype=np.float32)
        self._log_ppr = np.log(self.optics.bg_ppr)
        self._north_east = np.array([[1, 0, 0], [0, 1, 0]], dtype=np.float32)

    def scene(self, position_ned, quat_body_to_ned, bands=None):
        """Linear BGR float32 image (H, W, 3) of the world, the pylon id buffer and the pylon windows.

        ``bands`` (rolling shutter): [(row0, row1, position, quat)] the pose each band of rows is
        exposed at; the pylons of each band are drawn from its pose, sky and ground from the given one."""
        cam, opt, env = self.camera, self.optics, self.env
        r_cn = cam.rotation_camera_to_ned(quat_body_to_ned)  # (3, 3) camera -> NED
        centre = cam.centre_ned(position_ned, quat_body_to_ned)
        rays = cv2.transform(opt.bg_rays_cam, r_cn.astype(np.float32))  # (h, w, 3) unit rays in NED, background grid
        background = self.sky.colour(rays)
        height = -float(centre[2])  # camera height above the ground plane [m]
        if height > 0:
            self._ground(background, rays, centre, height)
        image = cv2.resize(background, cam.size, interpolation=cv2.INTER_LINEAR)
        id_buffer = np.full(image.shape[:2], -1, dtype=np.int16)
        if not bands:
            windows = draw_pylons(image, id_buffer, opt.rays_cam, r_cn, opt.ppr, centre, cam, self.pylons, env)
            return image, id_buffer, windows, centre, r_cn
        parts = []
        for r0, r1, pos, quat in bands:
            rows = slice(r0, r1)
            parts.append((r0, draw_pylons(
                image[rows], id_buffer[rows], opt.rays_cam[rows], cam.rotation_camera_to_ned(quat), opt.ppr[rows],
                cam.centre_ned(pos, quat), cam, self.pylons, env, row0=r0,
            )))
        return image, id_buffer, merge_windows(parts), centre, r_cn

    def _ground(self, image, rays, centre, height):
        """Overwrite the pixels whose rays hit the ground with the hazed, sun-lit ground."""
        env = self.env
        down = np.ascontiguousarray(rays[..., 2])
        hit = down > MIN_DOWN
        if not hit.any():
            return
        down = np.maximum(down, MIN_DOWN)
        inv = 1.0 / down
        inv2 = cv2.merge([inv, inv])
        q = cv2.multiply(cv2.transform(rays, self._north_east), inv2)  # (north, east) per metre of descent
        distance = height * inv  # range along the unit ray [m]
        log_down = cv2.log(down)
        # footprint ~ range / (ppr sqrt(sin grazing)): geometric mean of along- and across-track
        footprint_log = float(np.log(height)) - 1.5 * log_down - self._log_ppr
        tex = self.ground.sample(q, footprint_log, distance, centre, height)  # B G R glint
        tex = cv2.multiply(tex, (*(float(c) for c in self.light), 3.0 * env.direct * env.brightness))
        # sun glint: the sun's specular reflection in the waves, weighted by the glint channel
        spec = cv2.multiply(cv2.pow(cv2.max(cv2.transform(rays, self._glint), 0.0), 300.0), cv2.extractChannel(tex, 3))
        col = cv2.add(cv2.cvtColor(tex, cv2.COLOR_BGRA2BGR), cv2.merge([spec, spec, spec]))
        fog = cv2.exp(distance * np.float32(-1.0 / env.visibility_m))  # transmittance
        fog3 = cv2.merge([fog, fog, fog])
        haze_bgr = tuple(float(c) for c in horizon_haze(env)) + (0.0,)
        col = cv2.add(cv2.multiply(col, fog3), cv2.multiply(1.0 - fog3, haze_bgr))
        cv2.copyTo(col, hit.view(np.uint8), image)

    def band_offsets(self) -> np.ndarray:
        """Rolling shutter: time [s] after the frame time at which each of the :data:`SHUTTER_BANDS` row
        bands is exposed (its middle row y: readout (y + 0.5) / H, the detector's convention); empty
        for a global shutter."""
        cam = self.camera
        if cam.readout_time <= 0:
            return np.zeros(0)
        edges = np.linspace(0, cam.height, SHUTTER_BANDS + 1).round()
        return cam.readout_time * (0.5 * (edges[:-1] + edges[1:])) / cam.height

    def render(self, position_ned, quat_body_to_ned, rates_body=(0.0, 0.0, 0.0), band_poses=None) -> Frame:
        """One video frame and its truth at an aircraft pose (CG NED, body->NED quaternion).

        ``band_poses`` (rolling shutter): (positions (B, 3), quats (B, 4)) at :meth:`band_offsets`; sky
        and ground are drawn from the middle band's pose, the pylons of every band from its own."""
        bands = None
        if band_poses is not None and len(band_poses[0]):
            edges = np.linspace(0, self.camera.height, len(band_poses[0]) + 1).round().astype(int)
            bands = [(int(edges[b]), int(edges[b + 1]), band_poses[0][b], band_poses[1][b])
                     for b in range(len(band_poses[0]))]
            mid = len(bands) // 2
            position_ned, quat_body_to_ned = band_poses[0][mid], band_poses[1][mid]
        image, id_buffer, windows, centre, r_cn = self.scene(position_ned, quat_body_to_ned, bands)
        image = self.optics.motion_blur(image, rates_body)
        image = self.optics.glare(image, (r_cn.T @ self._sun).astype(np.float32))
        out = self.optics.finish(image)
        rows = pylon_truth(
            id_buffer, self.optics.canopy_alpha, windows, centre, r_cn, self.camera, self.pylons, self.env
        )
        p = self.pylons
        truth = [(k, p.gate_id[k], int(p.index[k]), *rest) for k, *rest in rows]
        return Frame(out, truth)
