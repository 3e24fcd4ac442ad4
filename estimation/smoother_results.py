"""Result types of the smoothers (:mod:`estimation.smoother`): what a filter run leaves for
the report (:class:`FilterSignals`) and the smoothed estimate (:class:`SmootherResult`)."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from estimation import model
from estimation.filters import FilterResult, InnovationRecord


@dataclass
class FilterSignals:
    """What the report needs of one filter run, without its (K, 16, 16) covariance.

    ``x (K, 16)``, ``P_pos (K, 3, 3)`` (NED position block), ``P_diag (K, 16)``,
    ``innovations[name]``, AUKF-CS ``s_k``/``s_k_time``, IMM ``model_prob (K, 2)``;
    ``direction`` +1 forward, -1 backward (arrays always in ascending time).
    """

    direction: int
    x: np.ndarray
    P_pos: np.ndarray
    P_diag: np.ndarray
    innovations: dict[str, InnovationRecord]
    n_skipped: int = 0
    s_k: np.ndarray | None = None
    s_k_time: np.ndarray | None = None
    model_prob: np.ndarray | None = None
    gps_offset_end: tuple | None = None  # IMM with offset states: model 2's final offset (mean, cov)

    @classmethod
    def of(cls, res: FilterResult) -> FilterSignals:
        return cls(
            direction=res.direction,
            x=res.x.copy(),
            P_pos=res.P[:, model.POS, model.POS].copy(),
            P_diag=np.diagonal(res.P, axis1=1, axis2=2).copy(),
            innovations=res.innovations,
            n_skipped=res.n_skipped,
            s_k=res.s_k,
            s_k_time=res.s_k_time,
            model_prob=res.model_prob,
            gps_offset_end=res.gps_offset_end,
        )


@dataclass
class SmootherResult:
    """Smoothed estimates over the forward filter's grid, plus both runs' signals.

    ``time (K,)``, ``x (K, 16)``, ``P (K, 16, 16)`` smoothed (two-filter: rank 15, no
    variance along the unit quaternion, see :mod:`estimation.two_filter`);
    ``at_input``/``at_measurement (K,)`` of the forward grid; ``model_prob (K, 2)``
    smoothed IMM probabilities (two-filter IMM only); ``forward``/``backward``
    :class:`FilterSignals` (``backward`` None for the URTS); ``backward_prior`` the
    (x, P) the backward run started from at ``time[-1]``; ``fusion_keep (K, 5)`` (gated
    two-filter runs): per row and block of the error state (velocity, attitude, position,
    accelerometer bias, gyro bias) whether the backward estimate passed the fusion gate and
    was fused (:func:`estimation.two_filter.fusion_keep`).
    """

    method: str
    variant: str
    literal_paper: bool
    time: np.ndarray
    x: np.ndarray
    P: np.ndarray
    at_input: np.ndarray
    at_measurement: np.ndarray
    forward: FilterSignals
    backward: FilterSignals | None = None
    model_prob: np.ndarray | None = None
    backward_prior: tuple[np.ndarray, np.ndarray] | None = None
    fusion_keep: np.ndarray | None = None

    def nbytes(self) -> int:
        """Bytes held by the numpy arrays of this result (innovations included)."""
        return _nbytes(self)


def _nbytes(obj, seen=None) -> int:
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return obj.nbytes if obj.base is None or id(obj.base) not in seen else 0
    if isinstance(obj, dict):
        return sum(_nbytes(v, seen) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(_nbytes(v, seen) for v in obj)
    if hasattr(obj, "__dataclass_fields__"):
        return sum(_nbytes(getattr(obj, f.name), seen) for f in fields(obj))
    return 0
