"""The georeferenced course as vision sees it: plain arrays, no dependency on pipeline.

``pipeline`` converts its Track (pipeline.io.track) into a :class:`Course`; vision never
imports pipeline.  Positions are local NED north/east [m] about the track origin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SHAPES = ("symmetric", "asymmetric")


@dataclass(frozen=True)
class PylonDesign:
    """A gate's pylon design (gates.yaml `pylon`, docs/gates.md).  The default - not ``given`` - covers the
    solid and the banded designs: a symmetric cone 5 m wide at the water and 1 m at the top, whose coloured
    part is at least a quarter of its height."""

    shape: str = "symmetric"  # or "asymmetric": inner edge vertical over the base circle's inner point
    base_width: float = 5.0  # [m] diameter at the water
    top_width: float = 1.0  # [m] diameter at the top
    fabric: str = "colour"  # "colour" (the gate's) or "white"
    bands: tuple[tuple[float, float], ...] = ()  # parts of the height (0 base, 1 top) in the other paint
    given: bool = False  # from the track file

    def lean(self, height: float) -> float | None:
        """Horizontal lean of the pylon's axis per metre of height (towards the gate's other pylon): the
        asymmetric cone's axis runs from the base circle's centre to the top circle's, (base - top) / 2
        inward over the height; 0 for a symmetric cone; None for the default design (measured instead)."""
        if not self.given:
            return None
        return 0.5 * (self.base_width - self.top_width) / height if self.shape == "asymmetric" else 0.0

    def coloured_fraction(self) -> float:
        """The longest part of the height in the gate's colour (what a colour mask finds in one piece):
        the longest band on white fabric, the longest stretch between bands on coloured fabric; 1/4 for
        the default design (solid: the painted cone between white rings; banded: the top third)."""
        if not self.given:
            return 0.25
        edges = [0.0, *[v for b in self.bands for v in b], 1.0]
        gaps = [edges[i + 1] - edges[i] for i in range(0, len(edges) - 1, 2)]  # stretches between bands
        runs = [b - a for a, b in self.bands] if self.fabric == "white" else gaps
        return max(max(runs, default=0.0), 1e-3)


@dataclass(frozen=True)
class CourseGate:
    id: str
    colour: str  # pylon colour name, a key of DetectorParams.colours
    pylons: np.ndarray  # (2, 2) north/east of the pylon bases, ordered (left, right) for the flight direction
    height: float  # pylon height [m]
    normal: np.ndarray  # (2,) unit flight direction through the gate (north, east)
    maneuver_after: str | None = None  # a turn after the gate ('high_g_turn', ...): the next leg is no line
    design: PylonDesign = field(default_factory=PylonDesign)

    @property
    def centre(self) -> np.ndarray:
        return self.pylons.mean(axis=0)

    @property
    def width(self) -> float:
        return float(np.linalg.norm(self.pylons[1] - self.pylons[0]))

    @property
    def right(self) -> np.ndarray:
        """Unit lateral axis of the gate line, to the right of the flight direction (north, east)."""
        return np.array([-self.normal[1], self.normal[0]])


@dataclass(frozen=True)
class Course:
    gates: dict[str, CourseGate]
    sequence: tuple[tuple[int, str], ...]  # every passage of the race in order: (lap from 1, gate id)

    @property
    def colours(self) -> set[str]:
        return {g.colour for g in self.gates.values()}


def make_gate(
    gate_id: str, colour: str, pylons_ne: np.ndarray, height: float, normal: np.ndarray, maneuver_after=None,
    design: PylonDesign | None = None,
) -> CourseGate:
    """A CourseGate with its pylons ordered left then right for the flight direction ``normal``."""
    pylons = np.asarray(pylons_ne, dtype=float)[:, :2]
    n = np.asarray(normal, dtype=float)[:2]
    n = n / np.linalg.norm(n)
    right = np.array([-n[1], n[0]])
    order = np.argsort(pylons @ right)
    return CourseGate(str(gate_id), str(colour), pylons[order], float(height), n, maneuver_after,
                      design or PylonDesign())
