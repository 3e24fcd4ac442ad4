"""The camera-fix table (``fixes.csv`` / ``fixes.parquet``): its columns, its one writer and its one reader.

Contract: docs/architecture.md ("Camera fixes").  Rows are gate passages timed on the
telemetry clock with the crossing point on the gate line and its covariance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import RacepathError
from pipeline.io.atomic import write_table
from pipeline.io.columns import describe_rows, numeric_column
from pipeline.io.telemetry import read_table

FIX_COLUMNS = {
    "time": "float64", "gate_id": "object", "lap": "int64", "north": "float64", "east": "float64",
    "cov_nn": "float64", "cov_ne": "float64", "cov_ee": "float64", "frame_first": "int64",
    "frame_last": "int64", "confidence": "float64", "lateral_offset": "float64", "sigma_time": "float64",
    "speed": "float64",
}  # fmt: skip
FILES = ("fixes.csv", "fixes.parquet")


def fixes_frame(fixes) -> pd.DataFrame:
    """Camera fixes (``vision.stage.CameraFix``) as the contract's table; an empty table keeps its columns."""
    rows = [
        {
            "time": f.time, "gate_id": f.gate_id, "lap": f.lap, "north": f.north, "east": f.east,
            "cov_nn": f.cov[0, 0], "cov_ne": f.cov[0, 1], "cov_ee": f.cov[1, 1], "frame_first": f.frame_first,
            "frame_last": f.frame_last, "confidence": f.confidence, "lateral_offset": f.lateral_offset,
            "sigma_time": f.sigma_time, "speed": f.speed,
        }
        for f in fixes
    ]  # fmt: skip
    return pd.DataFrame(rows, columns=list(FIX_COLUMNS)).astype(FIX_COLUMNS)


def empty_fixes() -> pd.DataFrame:
    return fixes_frame([])


def read_fixes(path: str | Path, track=None) -> pd.DataFrame:
    """A camera-fix table (CSV or Parquet) in the contract, validated; ``track`` (optional) checks the gate ids.

    Every problem raises one RacepathError naming the file, the column and the rows: a missing column,
    a value that is not a finite number, a lap below 1, a covariance that is not positive definite, a
    negative sigma or speed, a confidence outside [0, 1], frames out of order, an unknown gate."""
    src = str(path)
    raw = read_table(path)
    missing = [c for c in FIX_COLUMNS if c not in raw.columns]
    if missing:
        raise RacepathError(f"{src}: missing column(s) {', '.join(missing)} of the camera-fix contract")
    values = {}
    for c, dtype in FIX_COLUMNS.items():
        if c == "gate_id":
            continue
        v = numeric_column(raw[c], src, f"'{c}'")
        bad = np.flatnonzero(~np.isfinite(v))
        if len(bad):
            raise RacepathError(f"{src}: column '{c}' is empty at {describe_rows(bad)}")
        if dtype == "int64":
            bad = np.flatnonzero((v != np.round(v)) | (np.abs(v) > 2**53))
            if len(bad):
                raise RacepathError(f"{src}: column '{c}' must hold integers, got {v[bad[0]]:g} "
                                    f"at {describe_rows(bad)}")
        values[c] = v
    gate = raw["gate_id"]
    empty = np.flatnonzero(gate.isna().to_numpy())
    if len(empty):
        raise RacepathError(f"{src}: column 'gate_id' is empty at {describe_rows(empty)}")
    gate_id = gate.astype(str).str.strip()
    det = values["cov_nn"] * values["cov_ee"] - values["cov_ne"] ** 2
    checks = [
        ("lap", values["lap"] < 1, "a lap counts from 1"),
        ("cov_nn cov_ne cov_ee", (values["cov_nn"] <= 0) | (values["cov_ee"] <= 0) | (det <= 0),
         "the covariance must be positive definite"),
        ("sigma_time", values["sigma_time"] < 0, "must not be negative"),
        ("speed", values["speed"] < 0, "must not be negative"),
        ("confidence", (values["confidence"] < 0) | (values["confidence"] > 1), "must lie in [0, 1]"),
        ("frame_first frame_last", values["frame_first"] > values["frame_last"], "frame_first after frame_last"),
    ]
    if track is not None:
        checks.append(("gate_id", ~gate_id.isin(list(track.gates)).to_numpy(), f"not a gate of {track.source}"))
    for name, bad, why in checks:
        rows = np.flatnonzero(bad)
        if len(rows):
            raise RacepathError(f"{src}: column(s) '{name}' at {describe_rows(rows)}: {why}")
    frame = pd.DataFrame({c: (gate_id if c == "gate_id" else values[c]) for c in FIX_COLUMNS})
    return frame.astype(FIX_COLUMNS).sort_values("time", kind="stable").reset_index(drop=True)


def write_fixes(folder: str | Path, frame: pd.DataFrame) -> None:
    """``folder/fixes.csv`` and ``folder/fixes.parquet`` (same rows), atomically; never a non-finite value."""
    numeric = frame.select_dtypes("number").to_numpy(dtype=float)
    if not np.all(np.isfinite(numeric)):
        raise RacepathError("internal: a camera fix has a non-finite value; nothing written")
    frame = frame[list(FIX_COLUMNS)].astype(FIX_COLUMNS)
    for name in FILES:
        write_table(Path(folder) / name, frame)
