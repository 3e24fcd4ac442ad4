"""The pylon-bearing table (``bearings.csv``): its columns, its one writer and its one reader.

Contract (docs/architecture.md, "Pylon bearings"): one row per identified pylon per video frame, on the
telemetry clock.  ``base_x base_y base_z`` and ``top_x top_y top_z``: unit rays in BODY axes (FRD; the
camera's mounting rotation applied) from the camera centre to the pylon's base and top ends; ``north east
base_down`` and ``top_north top_east top_down`` [m, NED]: the points they see (the top differs from the base
horizontally where the pylon's axis leans: the asymmetric cone); ``lever_x lever_y lever_z`` [m, body]: the camera
centre from the CG; ``sigma_cross_base sigma_cross_top sigma_along_base sigma_along_top`` [rad]: the
detector's angular noise at each end across and along the pylon's image axis (pixel noise through the
lens); ``rho_cross``: the correlation of the two ends' across-axis errors (one azimuth for the pylon);
``dt_base dt_top`` [s]: a rolling shutter's row time of each end minus ``time`` (0: global shutter).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import RacepathError
from pipeline.io.atomic import write_table

BEARING_COLUMNS = {
    "time": "float64", "frame": "int64", "gate_id": "object", "lap": "int64", "pylon": "int64",
    "base_x": "float64", "base_y": "float64", "base_z": "float64",
    "top_x": "float64", "top_y": "float64", "top_z": "float64",
    "north": "float64", "east": "float64", "base_down": "float64",
    "top_north": "float64", "top_east": "float64", "top_down": "float64",
    "lever_x": "float64", "lever_y": "float64", "lever_z": "float64",
    "sigma_cross_base": "float64", "sigma_cross_top": "float64", "sigma_along_base": "float64",
    "sigma_along_top": "float64", "rho_cross": "float64", "dt_base": "float64", "dt_top": "float64",
    "confidence": "float64",
}  # fmt: skip
FILE = "bearings.csv"
RAYS = (["base_x", "base_y", "base_z"], ["top_x", "top_y", "top_z"])
SIGMAS = ["sigma_cross_base", "sigma_cross_top", "sigma_along_base", "sigma_along_top"]


def empty_bearings() -> pd.DataFrame:
    return pd.DataFrame(columns=list(BEARING_COLUMNS)).astype(BEARING_COLUMNS)


def write_bearings(folder: str | Path, frame: pd.DataFrame) -> None:
    """``folder/bearings.csv`` atomically; never a non-finite value."""
    frame = frame[list(BEARING_COLUMNS)].astype(BEARING_COLUMNS)
    if not np.all(np.isfinite(frame.select_dtypes("number").to_numpy(dtype=float))):
        raise RacepathError("internal: a pylon bearing has a non-finite value; nothing written")
    write_table(Path(folder) / FILE, frame)


def read_bearings(path: str | Path, track=None) -> pd.DataFrame:
    """A bearings table, every column checked: finite numbers, unit rays (|r| within 1e-3 of 1, then
    renormalised), positive sigmas, |rho| <= 1, pylon 0 or 1, laps >= 1, the track's gate ids.  Errors name
    the file and the row."""
    path = Path(path)
    try:
        frame = pd.read_csv(path, dtype={"gate_id": str})
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise RacepathError(f"{path}: not a readable bearings table: {exc}") from None
    missing = [c for c in BEARING_COLUMNS if c not in frame.columns]
    if missing:
        raise RacepathError(f"{path}: missing column(s) {', '.join(missing)}")
    numeric = [c for c, t in BEARING_COLUMNS.items() if t != "object"]
    values = frame[numeric].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise RacepathError(f"{path}: row {r + 2}: column '{numeric[c]}' is not a finite number")
    frame[numeric] = values
    checks = [
        (lambda f: f["pylon"].isin([0, 1]) & (f["pylon"] == f["pylon"].round()), "'pylon' must be 0 or 1"),
        (lambda f: (f["lap"] >= 1) & (f["lap"] == f["lap"].round()), "'lap' must be an integer >= 1"),
        (lambda f: (f[SIGMAS] > 0).all(axis=1), "the sigmas must be > 0"),
        (lambda f: f["rho_cross"].abs() <= 1.0, "'rho_cross' must lie in [-1, 1]"),
        (lambda f: (f[["dt_base", "dt_top"]].abs() <= 1.0).all(axis=1),
         "a row time more than 1 s off (dt_base/dt_top)"),
    ]
    for ray in RAYS:
        norm = np.linalg.norm(frame[ray].to_numpy(float), axis=1)
        checks.append((lambda f, n=norm: pd.Series(np.abs(n - 1.0) <= 1e-3, index=f.index),
                       f"{ray} is not a unit ray"))
    if track is not None:
        checks.append((lambda f: f["gate_id"].isin(list(track.gates)), "unknown gate id"))
    for test, message in checks:
        ok = np.asarray(test(frame), dtype=bool)
        if not ok.all():
            raise RacepathError(f"{path}: row {int(np.argmin(ok)) + 2}: {message}")
    for ray in RAYS:
        v = frame[ray].to_numpy(float)
        frame[ray] = v / np.linalg.norm(v, axis=1, keepdims=True)
    return frame.astype(BEARING_COLUMNS).sort_values(["time", "pylon"], kind="stable").reset_index(drop=True)
