"""Result types passed between the end-to-end stages (estimate -> evaluate -> record -> report).

Plain dataclasses of numpy arrays, independent of the estimation package's own
result classes: :mod:`pipeline.stages.estimate` converts those into :class:`Estimate`,
and the evaluator, the Rerun recorder and the report only read these.

The twelve variants of the paper's Table 1 are listed in :data:`VARIANTS` in the
table's row order, followed by Smoother 4 and Smoother 4 + G (the factor-graph smoother) and the
bearing-aided Filter 3 + B, Smoother 3 + B, Filter 3 + B + G, Smoother 3 + B + G.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from estimation import model


@dataclass(frozen=True)
class Variant:
    key: str  # file/entity name, e.g. "smoother3_g"
    label: str  # the paper's name, e.g. "Smoother 3 + G"
    filter: str  # "ukf" (Filter 1), "aukf" (Filter 2), "imm" (Filter 3), "graph" (Smoother 4)
    smoothed: bool  # two-filter smoother over the filter's forward and backward runs
    camera: bool  # "+ G": camera gate fixes assimilated
    bearings: bool = False  # "+ B": per-frame pylon bearings assimilated (estimation.bearing)


_FILTERS = (("ukf", 1), ("aukf", 2), ("imm", 3))
VARIANTS: tuple[Variant, ...] = tuple(
    Variant(
        key=f"{'smoother' if smoothed else 'filter'}{number}{'_g' if camera else ''}",
        label=f"{'Smoother' if smoothed else 'Filter'} {number}{' + G' if camera else ''}",
        filter=name,
        smoothed=smoothed,
        camera=camera,
    )
    for camera in (False, True)
    for name, number in _FILTERS
    for smoothed in (False, True)
) + tuple(  # beyond the paper: Smoother 4, the factor-graph smoother (pipeline.stages.graph_variant)
    Variant(key=f"smoother4{'_g' if camera else ''}", label=f"Smoother 4{' + G' if camera else ''}", filter="graph",
            smoothed=True, camera=camera)
    for camera in (False, True)
) + tuple(  # beyond the paper: Filter / Smoother 3 with the per-frame pylon bearings ("+ B"), and with the fixes
    Variant(key=f"{'smoother' if smoothed else 'filter'}3_b{'g' if camera else ''}",
            label=f"{'Smoother' if smoothed else 'Filter'} 3 + B{' + G' if camera else ''}", filter="imm",
            smoothed=smoothed, camera=camera, bearings=True)
    for camera in (False, True)
    for smoothed in (False, True)
)
VARIANT_BY_KEY = {v.key: v for v in VARIANTS}


@dataclass(frozen=True)
class Signal:
    """A sampled signal: ``time (n,)`` [s] and ``values (n, m)``."""

    time: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.time, dtype=float).reshape(-1)
        v = np.asarray(self.values, dtype=float)
        if v.ndim == 1:
            v = v[:, None]
        if v.shape[0] != t.shape[0]:
            raise ValueError(f"Signal: {t.shape[0]} times but {v.shape[0]} value rows")
        object.__setattr__(self, "time", t)
        object.__setattr__(self, "values", v)

    def __len__(self) -> int:
        return self.time.shape[0]


@dataclass(frozen=True)
class Innovations:
    """Innovations nu_k = y_k - y_hat (eq. 12) of one measurement stream and their covariances P^yy."""

    time: np.ndarray  # (n,)
    nu: np.ndarray  # (n, m)
    S: np.ndarray  # (n, m, m)
    accepted: np.ndarray | None = None  # (n,) bool: passed the innovation gate (None: no gate information)


@dataclass
class Estimate:
    """One variant's estimate on its time grid (docs/architecture.md, "Run folder")."""

    variant: Variant
    time: np.ndarray  # (K,) telemetry seconds
    x: np.ndarray  # (K, n) states, estimation.model.state_names(n): 16, or 18 with the wind w_N w_E
    P_pos: np.ndarray  # (K, 3, 3) position covariance [m^2]
    innovations: dict[str, Innovations] = field(default_factory=dict)
    s_k: Signal | None = None  # AUKF-CS scale factor at GPS epochs (eq. 13)
    model_prob: np.ndarray | None = None  # (K, 2) IMM model probabilities on ``time``
    runtime_s: float = float("nan")
    rejected: dict[str, int] = field(default_factory=dict)  # samples per stream the innovation gate rejected
    rejected_backward: dict[str, int] | None = None  # the same in the smoother's backward run
    rejected_time: dict[str, np.ndarray] = field(default_factory=dict)  # their stamps (forward run)
    fusion_unfused: int | None = None  # gated two-filter smoother: grid rows with a backward block not fused
    P_wind: np.ndarray | None = None  # (K, 2, 2) covariance of the wind states [m^2/s^2] (18-state runs)

    @property
    def wind(self) -> np.ndarray | None:
        """Estimated horizontal wind (K, 2) [m/s, NED velocity of the air], None without wind states."""
        return self.x[:, model.WIND] if model.has_wind(self.x) else None

    @property
    def position(self) -> np.ndarray:
        return self.x[:, 7:10]

    def position_at(self, t) -> np.ndarray:
        """Linearly interpolated NED position at the times ``t`` (..., 3)."""
        t = np.asarray(t, dtype=float)
        return np.stack([np.interp(t, self.time, self.x[:, 7 + i]) for i in range(3)], axis=-1)

    def P_pos_at(self, t) -> np.ndarray:
        """Position covariance at the times ``t``, linearly interpolated element-wise (..., 3, 3)."""
        t = np.asarray(t, dtype=float)
        flat = self.P_pos.reshape(-1, 9)
        out = np.stack([np.interp(t, self.time, flat[:, i]) for i in range(9)], axis=-1)
        return out.reshape(t.shape + (3, 3))


@dataclass(frozen=True)
class Detections:
    """Pylon boxes found in the video, one row per box."""

    frame: np.ndarray  # (n,) frame index of each box, non-decreasing
    mins: np.ndarray  # (n, 2) pixel top-left
    sizes: np.ndarray  # (n, 2) pixel width, height
    labels: tuple[str, ...] = ()  # optional per box (e.g. pylon colour or gate id)
    confidence: np.ndarray | None = None  # (n,)


@dataclass(frozen=True)
class VideoInfo:
    path: str  # MP4 file
    video_offset: float  # t_telemetry = t_pts - video_offset [s]
    frame_pts: np.ndarray  # (F,) presentation times [s]


@dataclass
class VisionOutput:
    """What the vision stage hands on: the camera fixes and the evidence to record."""

    fixes: pd.DataFrame  # the camera-fix contract (docs/architecture.md)
    video: VideoInfo | None = None
    detections: Detections | None = None
    regions: Detections | None = None  # guided detection: predicted pylon regions (labels: gate, pylon, range)
    rejected: Detections | None = None  # guided detection: rejected candidates (labels: colour and reason)
    frame_times: np.ndarray | None = None  # telemetry time of each frame
    stats: dict = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)
    bearings: pd.DataFrame | None = None  # per-frame pylon bearings (pipeline.io.bearings), None: none measured
    bearings_white: bool = True  # their errors correlated frame to frame (the detector's); False: drawn white
