"""First-order Gauss-Markov processes: the GPS offset (estimation.gps_offset) and the IMU's velocity error
(estimation.velocity_error) are both d(b)/dt = -b / tau + w, stationary sigma per axis."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GaussMarkov:
    """``sigma`` per axis (stationary), ``tau`` [s] correlation time; ``WHAT`` names it in errors."""

    sigma: float
    tau: float
    WHAT = "Gauss-Markov process"

    def __post_init__(self):
        for name in ("sigma", "tau"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{self.WHAT} {name} must be a positive number, got {v!r}")

    @property
    def variance(self) -> float:
        return float(self.sigma) ** 2
