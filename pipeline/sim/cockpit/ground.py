"""Procedural ground of the venue and its perspective sampling.

The ground is the plane down = 0.  West of a wavy shoreline lies the water (waves,
shallows, boats with wakes: blue and red hulls are distractors for a colour
threshold); east of it a beach, a promenade, a park strip and city blocks with red,
white and beige roofs (red roofs: the other distractor).  Three texture levels
(1 m, 4 m texels over +-1.6 km; 16 m texels over +-8 km) are blended by the pixel's
ground footprint, a hand-made mip-map that keeps the far field from shimmering.

Texture channels: B, G, R, and a water/glint weight (0 on land), all uint8.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from pipeline.sim.cockpit.scene import Environment

WATER_DEEP = np.array([0.52, 0.33, 0.09])
WATER_SHALLOW = np.array([0.64, 0.60, 0.30])
SAND = np.array([0.60, 0.76, 0.85])
PROMENADE = np.array([0.50, 0.52, 0.55])
PARK = np.array([0.22, 0.42, 0.26])
STREET = np.array([0.36, 0.37, 0.39])
ROOFS = np.array(
    [
        [0.16, 0.22, 0.72],  # red tiles
        [0.18, 0.28, 0.62],  # terracotta
        [0.86, 0.87, 0.88],  # white
        [0.62, 0.72, 0.80],  # beige
        [0.50, 0.50, 0.52],  # grey concrete
    ]
)
ROOF_P = np.array([0.18, 0.12, 0.30, 0.25, 0.15])
HULLS = np.array([[0.92, 0.92, 0.92], [0.70, 0.30, 0.05], [0.12, 0.12, 0.75]])  # white, blue, red
HULL_P = np.array([0.4, 0.3, 0.3])
BEACH_W, PROMENADE_W, PARK_W = 45.0, 25.0, 35.0  # m, east of the shoreline
BLOCK, STREET_W = 64.0, 14.0  # m: city grid pitch and street width
COURSE_NORTH, COURSE_EAST = (-600.0, 1400.0), (-250.0, 450.0)  # m: the water around the course
FAR_LEVEL_RES = 16.0  # m per texel of the far level
FAR_HALF_EXTENT = 8000.0  # m


@dataclass(frozen=True, eq=False)
class GroundLevel:
    texture: np.ndarray  # (n, m, 4) uint8: B G R glint
    north0: float  # north of the texture's first row edge [m]
    east0: float  # east of its first column edge [m]
    resolution: float  # m per texel


def _smooth_noise(rng, shape, cells, octaves=4):
    """Fractal value noise in [-1, 1] (cubic-upsampled random grids), float32 of ``shape``."""
    out = np.zeros(shape, dtype=np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        n = max(2, int(cells * 2**o))
        grid = rng.uniform(-1, 1, (n, n)).astype(np.float32)
        out += amp * cv2.resize(grid, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
    return out / total


def _inland(env: Environment, north, east):
    """Signed distance [m] inland from the nearest shore (< 0 on the water): the corniche to the
    east of the course, an island to its west."""
    east_shore = env.shore_east_m + 30.0 * np.sin(north / 260.0) + 12.0 * np.sin(north / 83.0 + 1.3)
    west_shore = env.shore_west_m + 25.0 * np.sin(north / 310.0 + 2.0) + 10.0 * np.sin(north / 67.0)
    return np.maximum(east - east_shore, west_shore - east)


def _layout(env: Environment, north, east, rng, detail: bool):
    """BGR float32 (n, m, 3) and glint weight (n, m) of the ground at grid points."""
    shape = north.shape
    noise = _smooth_noise(rng, shape, cells=max(4, shape[0] // 64))
    ds = _inland(env, north, east) + 8.0 * noise  # m inland
    col = np.empty(shape + (3,), dtype=np.float32)
    glint = np.zeros(shape, dtype=np.float32)

    water = ds < 0
    shallow = np.clip(1.0 + ds / 90.0, 0.0, 1.0)[..., None]  # 1 at the shore, 0 beyond 90 m out
    wcol = WATER_DEEP * (1 - shallow) + WATER_SHALLOW * shallow
    if detail:
        # waves: a few crossing swells of 6-14 m wavelength, and their sun-glint weight
        waves = np.zeros(shape, dtype=np.float32)
        for k, (wl, ang, ph) in enumerate([(9.0, 0.3, 0.0), (13.0, 1.1, 1.0), (6.5, -0.6, 2.0), (7.5, 2.2, 0.5)]):
            kx, ky = 2 * np.pi / wl * np.cos(ang), 2 * np.pi / wl * np.sin(ang)
            waves += np.sin(kx * north + ky * east + ph + 0.5 * k * noise).astype(np.float32)
        waves /= 4.0
        wcol = wcol * (1.0 + 0.14 * waves[..., None] + 0.10 * noise[..., None])
        glint = np.where(water, np.clip(0.55 + 0.45 * waves, 0, 1), 0.0)
    else:
        glint = np.where(water, 0.55, 0.0)
    col[:] = np.where(water[..., None], wcol, 0.0)

    land = ~water
    beach = land & (ds < BEACH_W)
    promenade = land & (ds >= BEACH_W) & (ds < BEACH_W + PROMENADE_W)
    park = land & (ds >= BEACH_W + PROMENADE_W) & (ds < BEACH_W + PROMENADE_W + PARK_W)
    city = land & (ds >= BEACH_W + PROMENADE_W + PARK_W)
    tone = (1.0 + 0.08 * noise)[..., None]
    col[beach] = (SAND * tone)[beach]
    col[promenade] = (PROMENADE * tone)[promenade]
    col[park] = (PARK * (1.0 + 0.25 * noise[..., None]))[park]
    if detail:
        col[city] = _city(env, north, east, rng)[city] * tone[city]
    else:
        mean_city = 0.3 * STREET + 0.7 * (roof_shares(env) @ ROOFS)
        col[city] = (mean_city * tone)[city]
    return col, glint


def roof_shares(env: Environment) -> np.ndarray:
    """Shares of the roof kinds: red tiles as the venue says, the others in their default proportions."""
    rest = ROOF_P[1:] * (1.0 - env.roof_red) / ROOF_P[1:].sum()
    return np.r_[env.roof_red, rest]


def _city(env: Environment, north, east, rng):
    """City blocks: streets on a grid, four lots per block, each lot's roof colour and inset
    drawn from a hashed random table (deterministic per seed)."""
    bi, bj = np.floor(north / BLOCK), np.floor(east / BLOCK)
    fn, fe = north - bi * BLOCK, east - bj * BLOCK  # position inside the block [m]
    street = (fn < STREET_W) | (fe < STREET_W)
    half = STREET_W + (BLOCK - STREET_W) / 2
    li = (bi * 2 + (fn >= half)).astype(np.int64)
    lj = (bj * 2 + (fe >= half)).astype(np.int64)
    table = 4096
    roof_kind = rng.choice(len(ROOFS), size=table, p=roof_shares(env))
    inset = rng.uniform(1.5, 6.0, size=table)
    shade = rng.uniform(0.85, 1.1, size=table)
    h = (li * 73856093 ^ lj * 19349663) % table
    # distance from the lot's edges: a yard (street-grey) ring around each building
    lot_n0 = np.where(fn >= half, half, STREET_W)
    lot_e0 = np.where(fe >= half, half, STREET_W)
    lot_len = (BLOCK - STREET_W) / 2
    edge = np.minimum.reduce([fn - lot_n0, lot_n0 + lot_len - fn, fe - lot_e0, lot_e0 + lot_len - fe])
    building = ~street & (edge > inset[h])
    col = np.empty(north.shape + (3,), dtype=np.float32)
    col[:] = STREET
    roof = ROOFS[roof_kind[h]] * shade[h][..., None]
    col[building] = roof[building]
    yard = ~street & ~building
    col[yard] = 0.7 * STREET + 0.3 * PARK
    return col


def _draw_boats(env: Environment, level: GroundLevel, rng):
    """Boats with white wakes on the water part of the detailed level, in place."""
    tex = level.texture
    n, m = tex.shape[:2]
    placed = 0
    for _ in range(env.boats * 20):
        if placed >= env.boats:
            break
        if placed % 2:  # half of them moored near the course, where the cockpit camera looks
            bn, be = rng.uniform(*COURSE_NORTH), rng.uniform(*COURSE_EAST)
        else:
            bn = level.north0 + rng.uniform(0, n * level.resolution)
            be = level.east0 + rng.uniform(0, m * level.resolution)
        if _inland(env, bn, be) > -40.0:
            continue
        length, beam = rng.uniform(8, 22), rng.uniform(3.0, 6.0)
        heading = rng.uniform(0, 360)
        hull = HULLS[rng.choice(len(HULLS), p=HULL_P)]
        r = level.resolution
        centre = ((be - level.east0) / r, (bn - level.north0) / r)  # (x = col, y = row)
        # texture rows grow with north, columns with east: angle measured from +x (east)
        angle = 90.0 - heading
        wake_len = length * rng.uniform(2.0, 5.0)
        back = (
            centre[0] - np.cos(np.radians(angle)) * wake_len / 2 / r,
            centre[1] - np.sin(np.radians(angle)) * wake_len / 2 / r,
        )
        wake = (180, 170, 150, 60)  # foam over the water, not white paint
        cv2.ellipse(tex, (back, (wake_len / r, beam * 1.2 / r), angle), wake, -1, cv2.LINE_AA)
        colour = tuple(int(255 * c) for c in hull) + (0,)
        cv2.ellipse(tex, (centre, (length / r, beam / r), angle), colour, -1, cv2.LINE_AA)
        placed += 1


def _grid(north0, east0, res, n, m):
    north = (north0 + (np.arange(n, dtype=np.float32) + 0.5) * res)[:, None] * np.ones((1, m), np.float32)
    east = (east0 + (np.arange(m, dtype=np.float32) + 0.5) * res)[None, :] * np.ones((n, 1), np.float32)
    return north, east


def _to_u8(col, glint):
    bgr = np.clip(col * 255.0, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(np.dstack([bgr, np.clip(glint * 255, 0, 255).astype(np.uint8)]))


@lru_cache(maxsize=4)
def ground_levels(env: Environment) -> tuple[GroundLevel, ...]:
    """The three texture levels of the venue (cached per environment)."""
    rng = np.random.default_rng(env.seed)
    res, half = env.texture_resolution_m, env.texture_half_extent_m
    n = int(round(2 * half / res))
    cn, ce = env.texture_centre_ne
    north, east = _grid(cn - half, ce - half, res, n, n)
    col, glint = _layout(env, north, east, rng, detail=True)
    fine = GroundLevel(_to_u8(col, glint), cn - half, ce - half, res)
    _draw_boats(env, fine, rng)
    mid_n = max(2, n // 4)
    mid = GroundLevel(
        cv2.resize(fine.texture, (mid_n, mid_n), interpolation=cv2.INTER_AREA),
        fine.north0,
        fine.east0,
        2 * half / mid_n,
    )
    far_res = max(FAR_LEVEL_RES, 16 * res)
    nf = int(round(2 * FAR_HALF_EXTENT / far_res))
    north, east = _grid(cn - FAR_HALF_EXTENT, ce - FAR_HALF_EXTENT, far_res, nf, nf)
    col, glint = _layout(env, north, east, rng, detail=False)
    far = GroundLevel(_to_u8(col, glint), cn - FAR_HALF_EXTENT, ce - FAR_HALF_EXTENT, far_res)
    return fine, mid, far


class GroundSampler:
    """Per-frame lookup of the venue's ground colour for rays that hit the plane down = 0.

    Rays enter as q = (north, east) / down of each unit ray (the ground point is the camera
    position plus height * q), so every texture map is one affine ``cv2.transform`` of q."""

    def __init__(self, levels: tuple[GroundLevel, ...]):
        self.levels = levels
        fine = levels[0]
        self.half = fine.texture.shape[0] * fine.resolution / 2
        self.centre = np.array([fine.north0 + self.half, fine.east0 + self.half])
        self.lev_per_log = 1.0 / np.log(levels[1].resolution / fine.resolution)

    def _map(self, level: GroundLevel, q, centre, height):
        r = level.resolution
        m = np.array(
            [
                [0.0, height / r, (centre[1] - level.east0) / r - 0.5],
                [height / r, 0.0, (centre[0] - level.north0) / r - 0.5],
            ],
            dtype=np.float32,
        )
        return cv2.transform(q, m)

    def sample(self, q, footprint_log, distance, centre, height):
        """Ground texture (H, W, 4) float32 in [0, 1] (B G R glint) for ray ratios q (H, W, 2),
        the log of each pixel's ground footprint [m] and the range to the ground [m]."""
        fine, mid, far = self.levels
        # level coordinate: 0 = fine texel size, 1 = mid, 2 = far (log scale of the footprint)
        lev = (footprint_log - float(np.log(fine.resolution))) * float(self.lev_per_log)
        # beyond the detailed textures' extent only the far level exists
        reach = self.half - float(np.linalg.norm(np.asarray(centre[:2]) - self.centre)) - 100.0
        lev = np.maximum(lev, (distance - reach) * 0.02)
        w1 = np.clip(lev, 0.0, 1.0).astype(np.float32, copy=False)
        w2 = np.clip(lev - 1.0, 0.0, 1.0).astype(np.float32, copy=False)
        tex = [
            cv2.remap(
                lv.texture, self._map(lv, q, centre, height), None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
            for lv in self.levels
        ]
        near = cv2.blendLinear(tex[0], tex[1], np.float32(1.0) - w1, w1)
        out = cv2.blendLinear(near, tex[2], np.float32(1.0) - w2, w2)
        return out.astype(np.float32) * np.float32(1.0 / 255.0)
