"""The georeferenced course as vision sees it: plain arrays, no dependency on pipeline.

``pipeline`` converts its Track (pipeline.io.track) into a :class:`Course`; vision never
imports pipeline.  Positions are local NED north/east [m] about the track origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CourseGate:
    id: str
    colour: str  # pylon colour name, a key of DetectorParams.colours
    pylons: np.ndarray  # (2, 2) north/east of the pylon bases, ordered (left, right) for the flight direction
    height: float  # pylon height [m]
    normal: np.ndarray  # (2,) unit flight direction through the gate (north, east)
    maneuver_after: str | None = None  # a turn after the gate ('high_g_turn', ...): the next leg is no line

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
    gate_id: str, colour: str, pylons_ne: np.ndarray, height: float, normal: np.ndarray, maneuver_after=None
) -> CourseGate:
    """A CourseGate with its pylons ordered left then right for the flight direction ``normal``."""
    pylons = np.asarray(pylons_ne, dtype=float)[:, :2]
    n = np.asarray(normal, dtype=float)[:2]
    n = n / np.linalg.norm(n)
    right = np.array([-n[1], n[0]])
    order = np.argsort(pylons @ right)
    return CourseGate(str(gate_id), str(colour), pylons[order], float(height), n, maneuver_after)
