"""Load and validate a gates.yaml track; geodetic -> local NED (schema: docs/gates.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pymap3d

from pipeline.errors import RacepathError
from pipeline.io.pylon_design import parse_design
from pipeline.io.strict_yaml import brief, finite_number, read_yaml
from vision.course import PylonDesign

TOP_KEYS = {"track", "origin", "laps", "order", "pylon_height", "pylon", "gates"}
GATE_KEYS = {"id", "colour", "pylons", "height", "maneuver_after", "heading", "pylon"}
PYLON_KEYS = {"lat", "lon", "north", "east"}
MANEUVERS = {"high_g_turn", "vertical_turn", "level_turn"}
MIN_PYLON_SEPARATION = 2.0  # m: closer pylons are a typo, not a gate
MAX_ORIGIN_DISTANCE = 20e3  # m: a course spans ~2 km; a pylon farther from the origin is a typo (0.2 deg)
# An air race flies 2-4 laps of 6-14 gates; the limits leave room for any session and bound the work that
# scales with the race's passages (the vision association aligns candidates with laps x gates slots).
MAX_LAPS = 50
MAX_GATES = 50


@dataclass(frozen=True)
class Origin:
    lat: float  # deg
    lon: float  # deg
    alt: float  # m above the WGS84 ellipsoid

    def to_ned(self, lat, lon, alt) -> np.ndarray:
        """Geodetic (deg, deg, m) -> NED (..., 3) [m] about this origin."""
        n, e, d = pymap3d.geodetic2ned(lat, lon, alt, self.lat, self.lon, self.alt)
        return np.stack(np.broadcast_arrays(n, e, d), axis=-1).astype(float)

    def to_geodetic(self, ned: np.ndarray) -> np.ndarray:
        """NED (..., 3) -> geodetic (..., 3) as (lat deg, lon deg, alt m)."""
        ned = np.asarray(ned, dtype=float)
        lat, lon, alt = pymap3d.ned2geodetic(ned[..., 0], ned[..., 1], ned[..., 2], self.lat, self.lon, self.alt)
        return np.stack(np.broadcast_arrays(lat, lon, alt), axis=-1).astype(float)


@dataclass(frozen=True)
class Gate:
    id: str
    colour: str
    pylons: np.ndarray  # (2, 3) NED of the pylon bases [m]
    height: float  # pylon height [m]
    maneuver_after: str | None
    design: PylonDesign = field(default_factory=PylonDesign)  # gates.yaml `pylon` (default: solid or banded)

    @property
    def centre(self) -> np.ndarray:
        """Centre of the gate line at ground level, NED (3,)."""
        return self.pylons.mean(axis=0)

    @property
    def width(self) -> float:
        return float(np.linalg.norm(self.pylons[1, :2] - self.pylons[0, :2]))

    @property
    def line(self) -> np.ndarray:
        """The gate line: the horizontal segment between the pylons, (2, 2) north/east."""
        return self.pylons[:, :2]


@dataclass(frozen=True)
class Track:
    name: str
    origin: Origin
    laps: int
    order: tuple[str, ...]
    gates: dict[str, Gate]
    normals: dict[str, np.ndarray]  # unit horizontal flight direction (north, east) per gate
    source: str

    def gate(self, gate_id: str) -> Gate:
        return self.gates[gate_id]

    def sequence(self) -> list[tuple[int, str]]:
        """Every passage of the race in order: (lap starting at 1, gate id)."""
        return [(lap, g) for lap in range(1, self.laps + 1) for g in self.order]

    def normal(self, gate_id: str) -> np.ndarray:
        return self.normals[gate_id]


def _fail(src: str, where: str, msg: str) -> RacepathError:
    return RacepathError(f"{src}: {where}: {msg}")


def _number(src, where, key, value, lo=-np.inf, hi=np.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(src, where, f"key '{key}' must be a number, got {type(value).__name__} {brief(value)}")
    number = finite_number(value)
    if number is None or not lo <= number <= hi:
        raise _fail(src, where, f"key '{key}' = {brief(value)} out of range [{lo}, {hi}]")
    return number


def _check_keys(src, where, mapping, allowed, required):
    if not isinstance(mapping, dict):
        raise _fail(src, where, f"expected a mapping, got {type(mapping).__name__}")
    for key in mapping:
        if key not in allowed:
            raise _fail(src, where, f"unknown key '{key}' (allowed: {', '.join(sorted(allowed))})")
    for key in required:
        if key not in mapping:
            raise _fail(src, where, f"missing key '{key}'")


def _pylon_ned(src, where, pylon, origin: Origin) -> np.ndarray:
    _check_keys(src, where, pylon, PYLON_KEYS, ())
    if ("lat" in pylon or "lon" in pylon) and ("north" in pylon or "east" in pylon):
        raise _fail(src, where, "give either 'lat'/'lon' or 'north'/'east', not both")
    if "lat" in pylon or "lon" in pylon:
        if "lat" not in pylon or "lon" not in pylon:
            raise _fail(src, where, "a geodetic pylon needs both 'lat' and 'lon'")
        lat = _number(src, where, "lat", pylon["lat"], -90.0, 90.0)
        lon = _number(src, where, "lon", pylon["lon"], -180.0, 180.0)
        ned = origin.to_ned(lat, lon, origin.alt)
        ned[2] = 0.0  # pylon bases stand on the origin's level (the ground/water plane)
        return ned
    if "north" in pylon or "east" in pylon:
        if "north" not in pylon or "east" not in pylon:
            raise _fail(src, where, "a local pylon needs both 'north' and 'east'")
        return np.array([_number(src, where, "north", pylon["north"]), _number(src, where, "east", pylon["east"]), 0.0])
    raise _fail(src, where, "a pylon needs 'lat'/'lon' or 'north'/'east'")


def _flight_directions(order, gates, headings) -> dict[str, np.ndarray]:
    """Gate normal oriented along the course: the gate's 'heading' if given, else from the
    previous to the next gate of the lap.  A spare gate (not in the order, never flown) and the gate of a
    one-gate lap without 'heading' keep the left-hand normal of their line (pylon 1 to pylon 2)."""
    normals = {}
    n = len(order)
    position = {gid: i for i, gid in enumerate(order)}
    for gid in [*order, *(g for g in gates if g not in position)]:
        line = gates[gid].line
        along = line[1] - line[0]
        normal = np.array([-along[1], along[0]]) / np.linalg.norm(along)
        if gid in headings:
            course = np.array([np.cos(headings[gid]), np.sin(headings[gid])])
        elif n > 1 and gid in position:
            i = position[gid]
            course = gates[order[(i + 1) % n]].centre[:2] - gates[order[i - 1]].centre[:2]
        else:
            course = normal
        normals[gid] = normal if float(normal @ course) >= 0.0 else -normal
    return normals


def parse_track(data, src: str = "<gates>") -> Track:
    """Validate a parsed gates.yaml mapping and build the Track in local NED."""
    if data is None:
        raise RacepathError(f"{src}: empty file, expected a track (schema: docs/gates.md)")
    _check_keys(src, "top level", data, TOP_KEYS, ("origin", "order", "gates"))
    if not isinstance(data.get("track", ""), str):
        raise _fail(src, "top level", f"key 'track' must be a string, got {type(data['track']).__name__}")
    o = data["origin"]
    _check_keys(src, "origin", o, {"lat", "lon", "alt"}, ("lat", "lon"))
    origin = Origin(
        _number(src, "origin", "lat", o["lat"], -90.0, 90.0),
        _number(src, "origin", "lon", o["lon"], -180.0, 180.0),
        _number(src, "origin", "alt", o.get("alt", 0.0), -500.0, 9000.0),
    )
    laps = data.get("laps", 1)
    if isinstance(laps, bool) or not isinstance(laps, int) or not 1 <= laps <= MAX_LAPS:
        raise _fail(src, "top level", f"key 'laps' must be an integer from 1 to {MAX_LAPS}, got {brief(laps)}")
    default_height = _number(src, "top level", "pylon_height", data.get("pylon_height", 25.0), 1.0, 200.0)
    design = parse_design(data["pylon"], src, "top level") if "pylon" in data else PylonDesign()
    if not isinstance(data["gates"], list) or not data["gates"]:
        raise _fail(src, "top level", "key 'gates' must be a non-empty list")
    if len(data["gates"]) > MAX_GATES:
        raise _fail(src, "top level", f"{len(data['gates'])} gates, more than a course has (at most {MAX_GATES})")

    gates: dict[str, Gate] = {}
    headings: dict[str, float] = {}
    for i, g in enumerate(data["gates"]):
        where = f"gate #{i + 1}"
        if isinstance(g, dict) and isinstance(g.get("id"), (str, int)) and not isinstance(g["id"], bool):
            where = f"gate '{g['id']}'"  # name the gate by its id as soon as it has a usable one
        _check_keys(src, where, g, GATE_KEYS, ("id", "pylons"))
        if isinstance(g["id"], bool) or not isinstance(g["id"], (str, int)):
            raise _fail(src, where, f"key 'id' must be a string, got {type(g['id']).__name__} {brief(g['id'])}")
        gid = str(g["id"])
        where = f"gate '{gid}'"
        if gid in gates:
            raise _fail(src, where, "duplicate gate id")
        pylons = g["pylons"]
        if not isinstance(pylons, list) or len(pylons) != 2:
            count = len(pylons) if isinstance(pylons, list) else type(pylons).__name__
            what = "missing pylon" if isinstance(pylons, list) and len(pylons) < 2 else "wrong pylon count"
            raise _fail(src, where, f"{what}: key 'pylons' needs exactly 2 pylons, got {count}")
        ned = np.stack([_pylon_ned(src, f"{where} pylon {k + 1}", p, origin) for k, p in enumerate(pylons)])
        far = float(np.max(np.hypot(ned[:, 0], ned[:, 1])))
        if far > MAX_ORIGIN_DISTANCE:
            raise _fail(
                src,
                where,
                f"pylon {far / 1e3:.1f} km from the origin (limit {MAX_ORIGIN_DISTANCE / 1e3:.0f} km): typo?",
            )
        sep = float(np.linalg.norm(ned[1, :2] - ned[0, :2]))
        if sep < MIN_PYLON_SEPARATION:
            raise _fail(src, where, f"pylons only {sep:.2f} m apart (minimum {MIN_PYLON_SEPARATION} m)")
        maneuver = g.get("maneuver_after")
        if maneuver is not None and (not isinstance(maneuver, str) or maneuver not in MANEUVERS):
            raise _fail(src, where, f"key 'maneuver_after' = {brief(maneuver)}, expected one of {sorted(MANEUVERS)}")
        colour = g.get("colour", "blue")
        if not isinstance(colour, str):
            raise _fail(src, where, f"key 'colour' must be a string, got {type(colour).__name__}")
        height = _number(src, where, "height", g.get("height", default_height), 1.0, 200.0)
        if "heading" in g:
            headings[gid] = np.radians(_number(src, where, "heading", g["heading"], -360.0, 360.0))
        own = parse_design(g["pylon"], src, where, design) if "pylon" in g else design
        if own.given and own.base_width >= sep:
            raise _fail(src, where, f"pylons {sep:.2f} m apart but {own.base_width:g} m wide at the base: they overlap")
        gates[gid] = Gate(id=gid, colour=colour, pylons=ned, height=height, maneuver_after=maneuver, design=own)

    order = data["order"]
    if not isinstance(order, list) or not order:
        raise _fail(src, "top level", "key 'order' must be a non-empty list of gate ids")
    order = tuple(str(x) for x in order)
    for gid in order:
        if gid not in gates:
            raise _fail(src, "order", f"names unknown gate '{gid}' (gates: {', '.join(gates)})")
    twice = sorted({g for g in order if order.count(g) > 1})
    if twice:
        raise _fail(src, "order", f"gate '{twice[0]}' appears twice in one lap")
    name = str(data.get("track", Path(src).stem))
    return Track(name, origin, laps, order, gates, _flight_directions(order, gates, headings), src)


def load_track(path: str | Path) -> Track:
    """Read and validate a gates.yaml file; every problem is one RacepathError naming file and key."""
    return parse_track(read_yaml(path), str(path))


def default_track_path() -> Path:
    """The embedded default track shipped at the repository root."""
    return Path(__file__).resolve().parents[2] / "gates.yaml"
