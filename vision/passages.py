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


def passage_window(gate: GateTrack, p: TimingParams, lean: float | None = None) -> PassageWindow | None:
    """Common, unbiased bearings of the two pylons within ``p.window`` before the last such frame; ``lean``:
    the pylons' axis lean per metre of height when the track gives their design (else measured)."""
    left = {o.frame: o for o in gate.left.obs}
    pairs: list[tuple[PylonObs, PylonObs]] = [(left[o.frame], o) for o in gate.right.obs if o.frame in left]
    pairs = [(a, b) for a, b in pairs if a.usable and b.usable]
    if len(pairs) < p.min_frames:
        return None
    t_end = 0.5 * (pairs[-1][0].time + pairs[-1][1].time)
    pairs = [(a, b) for a, b in pairs if 0.5 * (a.time + b.time) >= t_end - p.window]
    if len(pairs) < p.min_frames:
        return None
    times = np.array([0.5 * (a.time + b.time) for a, b in pairs])
    az = _at_camera_height(np.array([[a.azimuth, b.azimuth] for a, b in pairs]), pairs, lean)
    az = np.unwrap(az, axis=0)
    conf = float(np.mean([0.5 * (a.confidence + b.confidence) for a, b in pairs]))
    last = max(gate.left.obs[-1].frame, gate.right.obs[-1].frame)
    return PassageWindow(times, az, np.array([a.frame for a, _ in pairs]), conf, last)


def _at_camera_height(az: np.ndarray, pairs, known: float | None = None) -> np.ndarray:
    """Azimuths (n, 2) of each pylon's axis at the camera's height instead of the mean of its visible part.

    A leaning axis (the asymmetric cone) has, along its centre line, azimuth = az(h) + lean x tan(el)
    (vision.geometry.PylonBearing.lean): the mean over the visible part sits at the visible part's mean
    elevation tangent, which moves as the top and then the base leave the image - a drift the looming fit
    takes for range.  The axis point at the camera's height (tan el = 0) is one fixed point of the pylon:
    az(h) = mean - lean x tan_mid.  The measured slope is the lean's component across the line of sight,
    s cos(beta) for a lean s in the gate's plane seen at a bearing beta off the gate's normal; beta is half
    the two pylons' separation (the gate centre ahead), so the pylon's own lean s is the median of the
    window's slope / cos(beta) (one frame's slope is noisy) and each frame is corrected with s cos(beta).
    ``known``: s from the track's pylon design (inward, > 0 for the asymmetric cone; 0: vertical) instead.
    A vertical pylon has lean 0: unchanged."""
    cos_b = np.cos(0.5 * np.abs(np.angle(np.exp(1j * (az[:, 1] - az[:, 0])))))
    out = az.copy()
    for k in range(2):
        if known is None:
            lean = float(np.median(np.array([pair[k].lean for pair in pairs]) / cos_b))
        else:  # inward: towards the higher azimuth for the left pylon, the lower for the right one
            lean = known if k == 0 else -known
        out[:, k] -= lean * cos_b * np.array([pair[k].tan_mid for pair in pairs])
    return out


def fit_window(
    w: PassageWindow, width: float, sigma_bearing: float, heading: float | None, p: TimingParams,
    rejected: Counter | None = None,
) -> PassageFit | None:
    """Looming fit; ``heading`` = gate flight-direction azimuth when the azimuths are true (AHRS), else None;
    then the AHRS heading error (``p.ahrs_heading_sigma``) is the error both bearings of a frame share.

    A degenerate fit is None, its reason counted in ``rejected`` (vision.timing.FitRejected.reason)."""
    if heading is not None:
        beta = w.azimuths - heading
        beta = np.angle(np.exp(1j * beta))
        psi = np.zeros(len(w.times))
    else:
        beta, psi = w.azimuths, None
    try:
        return fit_passage(w.times, beta, width, sigma_bearing, psi,
                           sigma_common=p.ahrs_heading_sigma if psi is not None else 0.0)
    except FitRejected as exc:
        if rejected is not None:
            rejected[exc.reason] += 1
        return None


def passage_horizon(width: float, p: TimingParams) -> float:
    """[s] how long after the last fitted frame a crossing may be extrapolated: tau = sqrt(w / a), in which the
    hardest pull the race allows (``p.max_lateral_accel``) moves the aircraft 1/2 a tau^2 = w / 2 sideways - a
    camera the fit puts between the pylons by then cannot leave the gate (an aircraft turning away from a gate
    it will not pass, the case this bound is for, does so earlier).  The range at the last frame is v tau."""
    return float(np.sqrt(width / p.max_lateral_accel))


def is_passage(fit: PassageFit | None, w: PassageWindow, width: float, fps: float, p: TimingParams) -> bool:
    """The fitted camera crosses the gate line between the pylons shortly after the last frame
    (:func:`passage_horizon`)."""
    if fit is None or not np.isfinite(fit.t_cross) or not 10.0 < fit.speed < 200.0:
        return False
    dt = fit.t_cross - w.times[-1]
    return (
        -1.0 / max(fps, 1.0) <= dt <= passage_horizon(width, p)
        and abs(fit.lateral) <= (1.0 + p.lateral_margin) * 0.5 * width
    )
