"""The camera-fix table (``fixes.csv`` / ``fixes.parquet``): its columns, its one writer and reader.

Contract: docs/architecture.md ("Camera fixes").  Rows are gate passages timed on the
telemetry clock with the crossing point on the gate line and its covariance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import RacepathError
from pipeline.io.atomic import write_table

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


def write_fixes(folder: str | Path, frame: pd.DataFrame) -> None:
    """``folder/fixes.csv`` and ``folder/fixes.parquet`` (same rows), atomically; never a non-finite value."""
    numeric = frame.select_dtypes("number").to_numpy(dtype=float)
    if not np.all(np.isfinite(numeric)):
        raise RacepathError("internal: a camera fix has a non-finite value; nothing written")
    frame = frame[list(FIX_COLUMNS)].astype(FIX_COLUMNS)
    for name in FILES:
        write_table(Path(folder) / name, frame)
