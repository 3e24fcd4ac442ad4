"""Sky of a hazy coastal afternoon: a gradient by elevation, pale haze at the horizon,
a bright sun with its halo.  Also the aerial-perspective haze of ground and pylons.

The sky is a 2-D lookup table indexed by the ray's elevation and its angle from the
sun, sampled with ``cv2.remap``: per frame only a 2x4 affine map of the rays, a square
root and one remap, instead of transcendental functions on every pixel.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.sim.cockpit.scene import Environment

SUN = np.array([0.92, 0.98, 1.00], dtype=np.float32)  # BGR of the sun's glow at the default sun colour
SUN_DISC = np.radians(0.6)  # rad, apparent radius with the lens' bloom
LUT_SUN, LUT_ELEVATION = 1024, 1024


def horizon_haze(env: Environment) -> np.ndarray:
    """BGR of the haze at the horizon as the sensor sees it."""
    return (np.asarray(env.sky_horizon, dtype=np.float32) * np.float32(env.brightness)).astype(np.float32)


def sky_model(sin_elevation, sun_angle, env: Environment):
    """BGR (..., 3) of the sky for a ray's sin(elevation) and its angle from the sun [rad]."""
    elevation = np.arcsin(np.clip(sin_elevation, 0.0, 1.0))
    w = (1.0 - np.exp(-elevation / 0.28))[..., None]  # 0 at the horizon, -> 1 at the zenith
    col = np.asarray(env.sky_horizon, np.float32) * (1.0 - w) + np.asarray(env.sky_zenith, np.float32) * w
    # the sun's glow and disc: behind clouds (direct = 0) a broad bright patch remains
    glow = env.direct * (0.55 * np.exp(-sun_angle / 0.06) + 0.18 * np.exp(-sun_angle / 0.35))
    glow = glow + (1.0 - env.direct) * 0.12 * np.exp(-sun_angle / 0.5)
    if env.direct > 0:
        glow = np.where(sun_angle < SUN_DISC, 2.0, glow)
    sun = SUN * np.asarray(env.sun_colour, np.float32)
    return ((col + glow[..., None] * sun) * env.brightness).astype(np.float32)


class Sky:
    """The sky table of an environment and its per-frame lookup."""

    def __init__(self, env: Environment):
        self.sun = env.sun_ned.astype(np.float32)
        # table axes: a = sqrt((1 - cos(sun angle)) / 2) = sin(angle / 2), b = sqrt((1 + sin(el)) / 2)
        a = np.linspace(0.0, 1.0, LUT_SUN)
        b = np.linspace(0.0, 1.0, LUT_ELEVATION)
        sun_angle = 2.0 * np.arcsin(a)[None, :]
        sin_el = (2.0 * b * b - 1.0)[:, None]
        self.table = sky_model(
            np.broadcast_to(sin_el, (LUT_ELEVATION, LUT_SUN)), np.broadcast_to(sun_angle, (LUT_ELEVATION, LUT_SUN)), env
        )
        s = self.sun
        # rays (x) -> [(1 - s.x) / 2, (1 - x_down) / 2]
        self.affine = np.array([[-s[0] / 2, -s[1] / 2, -s[2] / 2, 0.5], [0.0, 0.0, -0.5, 0.5]], dtype=np.float32)

    def colour(self, rays_ned: np.ndarray) -> np.ndarray:
        """BGR (H, W, 3) float32 of the sky along unit NED rays (H, W, 3)."""
        m = cv2.max(cv2.transform(rays_ned, self.affine), 0.0)
        m = cv2.multiply(cv2.sqrt(m), (LUT_SUN - 1, LUT_ELEVATION - 1, 0, 0))
        return cv2.remap(self.table, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def haze(colour: np.ndarray, distance: np.ndarray, env: Environment) -> np.ndarray:
    """Aerial perspective: blend towards the horizon haze with the extinction along ``distance`` [m]."""
    fog = (1.0 - np.exp(-distance / env.visibility_m)).astype(np.float32)[..., None]
    return colour * (1.0 - fog) + horizon_haze(env) * fog


def sun_light(env: Environment) -> np.ndarray:
    """BGR light on a horizontal surface relative to the zenith sun: sky light plus direct sunlight
    (its colour), times the scene's brightness."""
    direct = env.direct * 0.45 * np.sin(np.radians(max(env.sun_elevation_deg, 0.0)))
    return (env.brightness * (env.ambient + direct * np.asarray(env.sun_colour))).astype(np.float32)
