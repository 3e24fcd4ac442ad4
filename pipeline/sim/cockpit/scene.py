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
    "print": (0.45, 0.42, 0.40),  # a sponsor print on white fabric: mid grey at the distances that matter
    # other hues of the two gate colours (the stress clips, bench/vision_stress.py: paints the detector was never
    # tuned on): a lighter cyan-blue (hue ~200 deg, less saturated) and an orange-red (hue ~15 deg)
    "cyan_blue": (0.85, 0.62, 0.25),
    "orange_red": (0.12, 0.34, 0.90),
}
OWN = "own"  # a band painted in the pylon's own colour (the gate's blue or red)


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
        inward = np.zeros((k, 2))
        for i in range(k):  # unit horizontal direction towards the other pylon of the gate (asymmetric cones)
            mates = [j for j in range(k) if j != i and gate_id[j] == gate_id[i]]
            if mates:
                d = base[mates[0], :2] - base[i, :2]
                inward[i] = d / max(float(np.linalg.norm(d)), 1e-9)
        object.__setattr__(self, "inward", inward)

    def __len__(self) -> int:
        return len(self.base_ned)

    @classmethod
    def none(cls) -> Pylons:
        return cls(np.zeros((0, 3)), np.zeros(0), (), (), np.zeros(0, dtype=int))


@dataclass(frozen=True)
class PylonStyle:
    """Red Bull Air Race 'Air Gate' look: a tapered fabric cone with painted bands.

    ``fabric`` is the paint of the cone (``"own"`` = the pylon's colour, or a :data:`PAINT`
    name); ``bands`` lists (from, to, paint) as fractions of the height over it.  An
    ``asymmetric`` cone keeps its inner edge (towards the other pylon of its gate) vertical
    over the base circle's inner point and inclines its outer edge (the post-2014 Air Gate);
    a symmetric one stands on its vertical axis.  The default is the project's first look:
    a solid coloured cone, a dark anchoring skirt at the base and white rings."""

    base_radius: float = 2.5  # m (5 m diameter at the water)
    top_radius: float = 0.5  # m
    bands: tuple[tuple[float, float, str], ...] = (
        (0.00, 0.06, "dark"),
        (0.30, 0.36, "white"),
        (0.60, 0.66, "white"),
        (0.92, 1.00, "white"),
    )
    fabric: str = OWN
    asymmetric: bool = False
    # the paint each gate colour is drawn with ((colour, paint name) pairs); absent: the colour's own PAINT
    hues: tuple[tuple[str, str], ...] = ()

    def radius(self, height_fraction):
        return self.base_radius + (self.top_radius - self.base_radius) * np.clip(height_fraction, 0.0, 1.0)

    def axis_shift(self, height_fraction):
        """Horizontal offset [m] of the cross-section's centre towards the gate's other pylon."""
        if not self.asymmetric:
            return np.zeros_like(np.asarray(height_fraction, dtype=float))
        return self.base_radius - self.radius(height_fraction)

    def paint_table(self, colour: str, n: int = 512) -> np.ndarray:
        """(n, 3) BGR paint along the height (index = height fraction * (n - 1))."""
        own = dict(self.hues).get(colour, colour)
        fabric = own if self.fabric == OWN else self.fabric
        table = np.tile(np.asarray(PAINT[fabric], dtype=np.float32), (n, 1))
        frac = np.linspace(0.0, 1.0, n)
        for lo, hi, paint in self.bands:
            table[(frac >= lo) & (frac <= hi)] = PAINT[own if paint == OWN else paint]
        return table

    def to_dict(self) -> dict:
        return {
            "base_radius": self.base_radius,
            "top_radius": self.top_radius,
            "fabric": self.fabric,
            "asymmetric": self.asymmetric,
            "bands": [list(b) for b in self.bands],
            "hues": [list(h) for h in self.hues],
        }


NINTH = 1.0 / 9.0  # an Air Gate is sewn from nine fabric segments
PYLON_DESIGNS = {
    # solid colour, dark skirt, white rings (the project's first look)
    "solid": PylonStyle(),
    # white fabric with bands of the gate colour: the coloured top third above the first white
    # segment, one coloured band in the middle and a coloured segment near the base
    "banded": PylonStyle(
        base_radius=2.5, top_radius=0.5, fabric="white",
        bands=((NINTH, 2 * NINTH, OWN), (4 * NINTH, 5 * NINTH, OWN), (6 * NINTH, 1.0, OWN)),
    ),
    # the 25 m asymmetric cone: coloured, two white segments and a sponsor print on a third
    "asymmetric": PylonStyle(
        base_radius=2.6, top_radius=0.4, asymmetric=True,
        bands=((2 * NINTH, 3 * NINTH, "white"), (3 * NINTH + 0.02, 4 * NINTH - 0.02, "print"),
               (6 * NINTH, 7 * NINTH, "white")),
    ),
}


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
    # light: sky colours (BGR), the sun's colour, sky (ambient) and direct shares, overall level
    sky_zenith: tuple[float, float, float] = (0.78, 0.50, 0.24)
    sky_horizon: tuple[float, float, float] = (0.86, 0.83, 0.80)  # also the colour of the haze
    sun_colour: tuple[float, float, float] = (1.0, 1.0, 1.0)  # BGR tint of direct sunlight
    ambient: float = 0.55  # sky light on any surface, relative to the zenith sun
    direct: float = 1.0  # share of direct sunlight (0 = overcast: no shading, no glint, no glare)
    brightness: float = 1.0  # scene radiance scale seen by the sensor (dusk: < 1, the noise stays)
    roof_red: float = 0.18  # share of red-tiled roofs among the city's buildings
    vibration_deg: float = 0.0  # RMS angular jitter of the camera on its mount (engine vibration) [deg]
    vibration_hz: float = 43.0  # its dominant frequency (2-blade propeller at 2600 rpm) [Hz]

    @property
    def sun_ned(self) -> np.ndarray:
        """Unit vector towards the sun in NED."""
        az, el = np.radians(self.sun_azimuth_deg), np.radians(self.sun_elevation_deg)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])


LIGHTS = {  # Environment overrides of the four lights the vision stage is tested under
    "noon": dict(sun_azimuth_deg=170.0, sun_elevation_deg=72.0, visibility_m=12000.0),
    # the sun 6 deg above the horizon ahead of the first legs (north): glare, flare, dark pylon faces
    "low_sun": dict(sun_azimuth_deg=5.0, sun_elevation_deg=6.0, visibility_m=7000.0,
                    sun_colour=(0.80, 0.92, 1.0)),
    "overcast": dict(sun_elevation_deg=40.0, direct=0.0, ambient=0.85, glare=False, visibility_m=3500.0,
                     sky_zenith=(0.70, 0.69, 0.66), sky_horizon=(0.80, 0.80, 0.79), exposure_s=1.0 / 125.0),
    # the sun just down in the west: orange horizon, dim scene, longer exposure (blur) and the same noise
    "dusk": dict(sun_azimuth_deg=265.0, sun_elevation_deg=1.5, visibility_m=6000.0, brightness=0.45,
                 sun_colour=(0.35, 0.62, 1.0), ambient=0.6, sky_zenith=(0.55, 0.33, 0.22),
                 sky_horizon=(0.55, 0.66, 0.88), exposure_s=1.0 / 60.0, noise_dn=3.0),
}

SCENERY = {  # Environment overrides of the venues
    "corniche": {},  # the demo's: beach and city to the east, an island to the west
    "open_water": dict(shore_east_m=4000.0, shore_west_m=-4000.0, boats=60),
    # a river 600 m wide between built-up banks with mostly red roofs
    "river": dict(shore_east_m=470.0, shore_west_m=-150.0, roof_red=0.55, boats=50),
}
