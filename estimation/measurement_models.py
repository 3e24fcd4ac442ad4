"""Measurement models that declare their structure, read by both backends.

A sensor's h (eq. 9 and beyond) is one of two kinds:

- **linear**: each row selects one state with a sign (AHRS quaternion e, GPS / camera [x_E, y_E],
  baro -z_E).  The numpy backend evaluates the generated ``h`` on sigma points; the compiled backend
  reads ``select`` / ``signs`` and computes the exact moments (the unscented transform is exact for a
  linear h, so both give the same numbers to round-off).
- **nonlinear**: a named function (``"tas"``, ``"bearing"``): the numpy backend evaluates ``h``, the
  compiled backend the kernel of the same name (:data:`estimation.fastukf.COMPILED`).  A model whose
  name has no kernel there is refused by the compiled backend with an error naming the stream, never
  run in numpy behind the caller's back.

A model is called like the function it declares: ``model(x)`` or ``model(x, params)`` (per-sample
parameters, bearings).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["MeasurementModel", "linear", "nonlinear"]


@dataclass(frozen=True, eq=False)
class MeasurementModel:
    """``name``; ``dim`` rows; linear: ``select`` (state index per row) and ``signs``; nonlinear:
    ``function`` x (..., n) [, params] -> (..., dim); ``quaternion``: the rows are a unit quaternion
    (q and -q resolved against the prediction)."""

    name: str
    dim: int
    select: tuple[int, ...] | None = None
    signs: tuple[float, ...] | None = None
    function: Callable | None = None
    quaternion: bool = False
    doc: str = ""

    @property
    def is_linear(self) -> bool:
        return self.select is not None

    def __call__(self, x: np.ndarray, params: np.ndarray | None = None) -> np.ndarray:
        if self.is_linear:
            return x[..., list(self.select)] * np.asarray(self.signs)
        return self.function(x) if params is None else self.function(x, params)


def linear(name: str, select, signs=None, quaternion: bool = False, doc: str = "") -> MeasurementModel:
    """A model whose rows select the states ``select`` with ``signs`` (default +1)."""
    select = tuple(int(i) for i in select)
    signs = tuple(float(s) for s in (signs if signs is not None else [1.0] * len(select)))
    if len(signs) != len(select) or any(s not in (1.0, -1.0) for s in signs):
        raise ValueError(f"measurement model {name!r}: one sign (+1 or -1) per selected state")
    return MeasurementModel(name, len(select), select, signs, quaternion=quaternion, doc=doc)


def nonlinear(name: str, function: Callable, dim: int, doc: str = "") -> MeasurementModel:
    """A model evaluated by ``function`` (numpy) and, compiled, by the kernel registered under ``name``."""
    return MeasurementModel(name, int(dim), function=function, doc=doc)
