"""What the renderer draws, as plain arrays: the pylons, their paint, the environment.

``vision`` never imports ``pipeline``: the pipeline turns its Track into
:class:`Pylons` (see ``pipeline.sim.clip.pylons_of_track``).  Colours are BGR in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PAINT = {  # BGR, linear-ish reflectance of the pylon fabric and the stripes
    "red": (0.10, 0.11, 0.82),
    "blue": (0.78, 0.36, 0.06),
    "white": (0.93, 0.93, 0.93),
    "dark": (0.13, 0.12, 0.13),
}


@dataclass(frozen=True, eq=False)
class Pylons:
    """k pylons standing on the ground plane (down = 0) up to ``height``.

    ``base_ned`` (k, 3) NED of the bases [m]; ``height`` (k,) [m]; ``colour`` k names
    from :data:`PAINT`; ``gate_id`` k gate names; ``index`` (k,) the pylon's number
    within its gate (0, 1, as listed in gates.yaml)."""

    base_ned: np.ndarray
    height: np.ndarray
    colour: tuple[str, ...]
    gate_id: tuple[str, ...]
    index: np.ndarray

    def __post_init__(self):
        base = np.asarray(self.base_ned, dtype=float).reshape(-1, 3)
        k = len(base)
        height = np.broadcast_to(np.asarray(self.height, dtype=float), (k,)).copy()
        index = np.broadcast_to(np.asarray(self.index, dtype=int), (k,)).copy()
        colour, gate_id = tuple(self.colour), tuple(str(g) for g in self.gate_id)
        if len(colour) != k or len(gate_id) != k:
            raise ValueError(f"pylons: {k} bases but {len(colour)} colours and {len(gate_id)} gate ids")
        for c in colour:
            if c not in PAINT:
                raise ValueError(f"pylons: unknown colour {c!r} (known: {', '.join(PAINT)})")
        if not (np.all(np.isfinite(base)) and np.all(height > 0)):
            raise ValueError("pylons: bases must be finite and heights positive")
        object.__setattr__(self, "base_ned", base)
        object.__setattr__(self, "height", height)
        object.__setattr__(self, "index", index)
        object.__setattr__(self, "colour", colour)
        object.__setattr__(self, "gate_id", gate_id)

    def __len__(self) -> int:
        return len(self.base_ned)

    @classmethod
    def none(cls) -> Pylons:
        return cls(np.zeros((0, 3)), np.zeros(0), (), (), np.zeros(0, dtype=int))


@dataclass(frozen=True)
class PylonStyle:
    """Red Bull Air Race 'Air Gate' look: a tapered fabric cone with painted bands.

    ``bands`` lists (from, to, paint) as fractions of the height, over the pylon's
    own colour: a dark anchoring skirt at the base and white rings."""

    base_radius: float = 2.5  # m (5 m diameter at the water)
    top_radius: float = 0.5  # m
    bands: tuple[tuple[float, float, str], ...] = (
        (0.00, 0.06, "dark"),
        (0.30, 0.36, "white"),
        (0.60, 0.66, "white"),
        (0.92, 1.00, "white"),
    )

    def radius(self, height_fraction):
        return self.base_radius + (self.top_radius - self.base_radius) * np.clip(height_fraction, 0.0, 1.0)

    def paint_table(self, colour: str, n: int = 512) -> np.ndarray:
        """(n, 3) BGR paint along the height (index = height fraction * (n - 1))."""
        table = np.tile(np.asarray(PAINT[colour], dtype=np.float32), (n, 1))
        frac = np.linspace(0.0, 1.0, n)
        for lo, hi, paint in self.bands:
            table[(frac >= lo) & (frac <= hi)] = PAINT[paint]
        return table


@dataclass(frozen=True)
class Environment:
    """Scene and sensor settings with their units; defaults describe the demo's venue:
    a corniche: the course over the water between the city's beach to the east and an
    island (beach, buildings) to the west."""

    seed: int = 7
    sun_azimuth_deg: float = 195.0  # from north, clockwise
    sun_elevation_deg: float = 28.0
    visibility_m: float = 9000.0  # haze: extinction length [m]
    shore_east_m: float = 480.0  # mean east coordinate of the corniche's shoreline (water to its west)
    shore_west_m: float = -320.0  # mean east coordinate of the island's shoreline (water to its east)
    texture_resolution_m: float = 1.0  # ground texel size near the course [m]
    texture_half_extent_m: float = 1200.0  # detailed ground texture spans +-this about texture_centre
    texture_centre_ne: tuple[float, float] = (450.0, 200.0)
    boats: int = 40
    exposure_s: float = 1.0 / 250.0  # shutter time: motion blur = body rate x exposure
    noise_dn: float = 2.0  # sensor noise standard deviation [8-bit digital numbers]
    canopy: bool = True  # draw the canopy frame and struts
    glare: bool = True  # sun bloom and lens flare
    vignetting: float = 0.22  # relative darkening at the edge of the field
    pylon_style: PylonStyle = field(default_factory=PylonStyle)

    @property
    def sun_ned(self) -> np.ndarray:
        """Unit vector towards the sun in NED."""
        az, el = np.radians(self.sun_azimuth_deg), np.radians(self.sun_elevation_deg)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])
