"""Gate passages from gate tracks: the looming fit on the last frames before the pylons leave.

A gate track is a passage when, at its end, the fitted distance to the gate line is
a few metres (the pylons left the image on both sides because the camera reached
the gate, not because the aircraft turned away), the crossing lies at most a short
extrapolation after the last frame, and the camera's lateral position is between
the pylons.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from vision.params import TimingParams
from vision.pylon_tracks import GateTrack, PylonObs
from vision.timing import FitRejected, PassageFit, fit_passage


@dataclass(frozen=True)
class PassageWindow:
    """The bearings a passage is timed from."""

    times: np.ndarray  # (n,) [s]
    azimuths: np.ndarray  # (n, 2) left, right [rad]
    frames: np.ndarray  # (n,)
    confidence: float  # mean detection confidence over the window
    last_frame: int  # last frame with either pylon detected
    inset: float = 0.0  # [m] the azimuths are of lines this far inside the pylon centres (asymmetric inner edges)


def passage_window(gate: GateTrack, p: TimingParams) -> PassageWindow | None:
    """Common, unbiased bearings of the two pylons within ``p.window`` before the last such frame."""
    left = {o.frame: o for o in gate.left.obs}
    pairs: list[tuple[PylonObs, PylonObs]] = [(left[o.frame], o) for o in gate.right.obs if o.frame in left]
    pairs = [(a, b) for a, b in pairs if a.usable and b.usable]
    if len(pairs) < p.min_frames:
        return None
    t_end = 0.5 * (pairs[-1][0].time + pairs[-1][1].time)
    pairs = [(a, b) for a, b in pairs if 0.5 * (a.time + b.time) >= t_end - p.window]
    if len(pairs) < p.min_frames:
        return None
    # asymmetric cones: the inner edges (the left pylon's at its higher azimuth, the right one's at its lower)
    # are vertical lines over the base circles' inner points, whatever part of the pylon is visible, where
    # the centre line shifts inward with the visible height; used when both pylons show it in most frames
    inner = [(a, b) for a, b in pairs if a.edge_side > 0 and b.edge_side < 0]
    inset = 0.0
    if len(inner) >= max(p.min_frames, 0.5 * len(pairs)):
        pairs, inset = inner, p.asymmetric_inset
    times = np.array([0.5 * (a.time + b.time) for a, b in pairs])
    if inset:
        az = np.array([[a.edge_azimuth, b.edge_azimuth] for a, b in pairs])
    else:
        az = np.array([[a.azimuth, b.azimuth] for a, b in pairs])
    az = np.unwrap(az, axis=0)
    conf = float(np.mean([0.5 * (a.confidence + b.confidence) for a, b in pairs]))
    last = max(gate.left.obs[-1].frame, gate.right.obs[-1].frame)
    return PassageWindow(times, az, np.array([a.frame for a, _ in pairs]), conf, last, inset)


def fit_window(
    w: PassageWindow, width: float, sigma_bearing: float, heading: float | None, p: TimingParams,
    rejected: Counter | None = None,
) -> PassageFit | None:
    """Looming fit; ``heading`` = gate flight-direction azimuth when the azimuths are true (AHRS), else None.

    A degenerate fit is None, its reason counted in ``rejected`` (vision.timing.FitRejected.reason)."""
    if heading is not None:
        beta = w.azimuths - heading
        beta = np.angle(np.exp(1j * beta))
        psi = np.zeros(len(w.times))
    else:
        beta, psi = w.azimuths, None
    try:
        return fit_passage(w.times, beta, width - 2.0 * w.inset, sigma_bearing, psi)
    except FitRejected as exc:
        if rejected is not None:
            rejected[exc.reason] += 1
        return None


def is_passage(fit: PassageFit | None, w: PassageWindow, width: float, fps: float, p: TimingParams) -> bool:
    """The fitted camera crosses the gate line between the pylons shortly after the last frame."""
    if fit is None or not np.isfinite(fit.t_cross) or not 10.0 < fit.speed < 200.0:
        return False
    dt = fit.t_cross - w.times[-1]
    return (
        -1.0 / max(fps, 1.0) <= dt <= p.max_extrapolation
        and fit.range_last <= p.max_exit_range
        and abs(fit.lateral) <= (1.0 + p.lateral_margin) * 0.5 * width
    )
