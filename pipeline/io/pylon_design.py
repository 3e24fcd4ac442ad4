"""The optional `pylon` key of gates.yaml: the design of a track's pylons (schema: docs/gates.md).

Absent, the default design applies (:class:`vision.course.PylonDesign`: a symmetric cone 5 m wide at the
water, 1 m at the top, whose coloured part is at least a quarter of its height: the solid and the banded
designs).  Given at the top level it applies to every gate; a gate's own `pylon` key overrides it.
"""

from __future__ import annotations

from pipeline.errors import RacepathError
from pipeline.io.strict_yaml import brief, finite_number
from vision.course import SHAPES, PylonDesign

DESIGN_KEYS = {"shape", "base_width", "top_width", "fabric", "bands"}
FABRICS = ("colour", "white")
MAX_BANDS = 20  # an Air Gate has nine fabric segments


def _fail(src: str, where: str, msg: str) -> RacepathError:
    return RacepathError(f"{src}: {where}: {msg}")


def _width(src, where, key, value, lo, hi) -> float:
    number = None if isinstance(value, bool) or not isinstance(value, (int, float)) else finite_number(value)
    if number is None or not lo <= number <= hi:
        raise _fail(src, where, f"key '{key}' must be a number from {lo} to {hi} m, got {brief(value)}")
    return number


def parse_design(data, src: str, where: str, base: PylonDesign | None = None) -> PylonDesign:
    """The `pylon` mapping at ``where`` (keys: :data:`DESIGN_KEYS`), over ``base`` (the track's design for a
    gate's override); one RacepathError naming file, place and key for anything wrong."""
    where = f"{where} pylon design"
    if not isinstance(data, dict):
        raise _fail(src, where, f"expected a mapping, got {type(data).__name__}")
    for key in data:
        if key not in DESIGN_KEYS:
            raise _fail(src, where, f"unknown key '{key}' (allowed: {', '.join(sorted(DESIGN_KEYS))})")
    d = base or PylonDesign()
    shape = data.get("shape", d.shape)
    if shape not in SHAPES:
        raise _fail(src, where, f"key 'shape' = {brief(shape)}, expected one of {list(SHAPES)}")
    fabric = data.get("fabric", d.fabric)
    if fabric not in FABRICS:
        raise _fail(src, where, f"key 'fabric' = {brief(fabric)}, expected one of {list(FABRICS)}")
    base_w = _width(src, where, "base_width", data.get("base_width", d.base_width), 0.1, 50.0)
    top_w = _width(src, where, "top_width", data.get("top_width", d.top_width), 0.0, 50.0)
    if top_w > base_w:
        raise _fail(src, where, f"key 'top_width' = {top_w:g} m wider than 'base_width' = {base_w:g} m")
    bands = data.get("bands", list(d.bands))
    if not isinstance(bands, list) or len(bands) > MAX_BANDS:
        raise _fail(src, where,
                    f"key 'bands' must be a list of at most {MAX_BANDS} [from, to] pairs, got {brief(bands)}")
    parts = []
    for k, band in enumerate(bands):
        ok = isinstance(band, list) and len(band) == 2 and all(
            not isinstance(v, bool) and isinstance(v, (int, float)) and finite_number(v) is not None for v in band)
        if not ok or not 0.0 <= band[0] < band[1] <= 1.0:
            raise _fail(src, where, f"key 'bands' item {k + 1} = {brief(band)}: expected [from, to] with "
                                    "0 <= from < to <= 1 (fractions of the height from the base)")
        parts.append((float(band[0]), float(band[1])))
    parts.sort()
    for (a0, a1), (b0, _) in zip(parts, parts[1:], strict=False):
        if b0 < a1:
            raise _fail(src, where, f"key 'bands': [{a0:g}, {a1:g}] and the next band overlap")
    if fabric == "white" and not parts:
        raise _fail(src, where, "white fabric needs 'bands' (the parts in the gate's colour): none is coloured")
    if fabric == "colour" and sum(b - a for a, b in parts) >= 1.0:
        raise _fail(src, where, "the white bands cover the whole height of the coloured fabric: none is coloured "
                                "(a white pylon with coloured bands is 'fabric: white' with those bands)")
    return PylonDesign(shape, base_w, top_w, fabric, tuple(parts), True)
