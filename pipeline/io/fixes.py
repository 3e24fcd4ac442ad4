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


# A passage timed by hand from a video or by a timing system, given without its own uncertainty:
# quantisation of one 30 fps video frame, uniform over 1/30 s -> sigma = (1/30)/sqrt(12).
DEFAULT_SIGMA_TIME = (1.0 / 30.0) / np.sqrt(12.0)  # s
REQUIRED = ("time", "gate_id", "lap")


def _read_table(path: Path) -> pd.DataFrame:
    try:
        if path.suffix == ".parquet":
            return pd.read_parquet(path)
        if path.suffix == ".csv":
            return pd.read_csv(path, dtype={"gate_id": str})
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise RacepathError(f"{path}: not a readable fixes table: {exc}") from None
    raise RacepathError(f"{path}: a fixes file must be .csv or .parquet")


def read_fixes(path: str | Path, track, speed_at, span: tuple[float, float] | None = None) -> pd.DataFrame:
    """A fixes file in the contract, or a reduced one: ``time, gate_id, lap`` and optionally
    ``lateral_offset`` [m, + right of the flight direction], ``sigma_time`` [s], ``speed`` [m/s],
    ``north, east, cov_nn, cov_ne, cov_ee``.  Missing columns are completed from the gate:
    the crossing point is the gate centre + lateral offset along the gate line; its variance
    along the line is the width^2/12 of a pass anywhere between the pylons when no lateral
    offset is given, along the normal (speed * sigma_time)^2, with ``speed_at(t)`` (the
    telemetry's airspeed) where the file has none.  A gate of one lap passed twice, or (with ``span``, the
    telemetry's first and last stamp) a fix outside the telemetry, is refused.  Errors name the file and row."""
    path = Path(path)
    frame = _read_table(path)
    missing = [c for c in REQUIRED if c not in frame.columns]
    if missing:
        raise RacepathError(f"{path}: missing column(s) {', '.join(missing)} "
                            f"(a fixes file needs {', '.join(REQUIRED)})")
    rows, seen = [], {}
    for i, r in enumerate(frame.to_dict("records")):
        where = f"{path}: row {i + 2 if path.suffix == '.csv' else i + 1}"
        gid = str(r["gate_id"])
        if gid not in track.gates:
            raise RacepathError(f"{where}: gate_id '{gid}' is not a gate of {track.name}")
        try:
            lap = int(r["lap"])
            t = float(r["time"])
        except (TypeError, ValueError, OverflowError):
            raise RacepathError(f"{where}: time and lap must be numbers") from None
        if not (np.isfinite(t) and 1 <= lap <= track.laps and float(r["lap"]) == lap):
            raise RacepathError(f"{where}: time must be finite and lap a whole number in 1..{track.laps}")
        if (lap, gid) in seen:
            raise RacepathError(f"{where}: gate '{gid}' of lap {lap} again (first on row {seen[(lap, gid)]}): a gate "
                                "is passed once per lap (wrong lap number?)")
        seen[(lap, gid)] = where.rsplit(" ", 1)[1]
        if span is not None and not span[0] <= t <= span[1]:
            raise RacepathError(f"{where}: time {t:.3f} s lies outside the telemetry "
                                f"({span[0]:.2f} to {span[1]:.2f} s): "
                                "a fix from another flight, or on another clock (the video's: subtract its offset)")
        gate, normal = track.gate(gid), track.normal(gid)
        right = np.array([-normal[1], normal[0]])
        lateral_given = "lateral_offset" in r and np.isfinite(_num(r.get("lateral_offset")))
        lateral = _num(r.get("lateral_offset")) if lateral_given else 0.0
        sigma_t = _num(r.get("sigma_time"))
        sigma_t = sigma_t if np.isfinite(sigma_t) and sigma_t > 0 else DEFAULT_SIGMA_TIME
        speed = _num(r.get("speed"))
        speed = speed if np.isfinite(speed) and speed > 0 else float(speed_at(t))
        point = gate.centre[:2] + lateral * right
        north, east = _num(r.get("north")), _num(r.get("east"))
        if np.isfinite(north) and np.isfinite(east):
            point = np.array([north, east])
        s_lat2 = 1.0 if lateral_given else gate.width**2 / 12.0
        with np.errstate(over="ignore"):  # absurd speeds or sigmas overflow to inf: refused below
            cov = np.square(np.float64(speed) * sigma_t) * np.outer(normal, normal) + s_lat2 * np.outer(right, right)
        given = [_num(r.get(k)) for k in ("cov_nn", "cov_ne", "cov_ee")]
        if all(np.isfinite(given)):
            cov = np.array([[given[0], given[1]], [given[1], given[2]]])
        if not (np.all(np.isfinite(point)) and np.all(np.isfinite(cov)) and np.isfinite(speed)):
            raise RacepathError(f"{where}: a value is not finite (no airspeed at t = {t:.3f} s?)")
        if np.linalg.eigvalsh(cov)[0] <= 0:
            raise RacepathError(f"{where}: cov_nn, cov_ne, cov_ee is not a positive definite covariance")
        rows.append({"time": t, "gate_id": gid, "lap": lap, "north": point[0], "east": point[1],
                     "cov_nn": cov[0, 0], "cov_ne": cov[0, 1], "cov_ee": cov[1, 1], "frame_first": -1,
                     "frame_last": -1, "confidence": 1.0, "lateral_offset": lateral, "sigma_time": sigma_t,
                     "speed": speed})
    out = pd.DataFrame(rows, columns=list(FIX_COLUMNS)).astype(FIX_COLUMNS)
    return out.sort_values("time", kind="stable").reset_index(drop=True)


def _num(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        return float("nan")


def merge_fixes(from_video: pd.DataFrame, from_file: pd.DataFrame) -> pd.DataFrame:
    """Both sets; a (lap, gate) in the file replaces the video's passage of it."""
    if not len(from_video):
        return from_file
    keys = set(zip(from_file["lap"], from_file["gate_id"], strict=True))
    keep = [(lap, g) not in keys for lap, g in zip(from_video["lap"], from_video["gate_id"], strict=True)]
    merged = pd.concat([from_video[keep], from_file], ignore_index=True)
    return merged.sort_values("time", kind="stable").reset_index(drop=True)
