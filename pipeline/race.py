"""Read a simulated race folder back (format: docs/architecture.md, "Simulated race folder")."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from pipeline.errors import RacepathError
from pipeline.gates import Track, load_track
from pipeline.io import read_yaml

FILES = ("telemetry.parquet", "truth.parquet", "truth_highrate.parquet", "passages.csv", "meta.yaml", "gates.yaml")


@dataclass
class Race:
    """A race folder in memory: the track, the raw telemetry table, the truth and the meta data."""

    folder: Path
    track: Track
    telemetry: pd.DataFrame  # the telemetry contract table (pipeline.telemetry loads it into Series)
    truth: pd.DataFrame  # true states at the IMU stamps
    truth_highrate: pd.DataFrame
    passages: pd.DataFrame  # lap, gate_id, time, north, east, down, lateral, altitude
    meta: dict

    @property
    def telemetry_path(self) -> Path:
        return self.folder / "telemetry.parquet"

    @property
    def unreliable_gps(self) -> list[dict]:
        """The unreliable GPS windows [{start, end, ...}] in seconds."""
        return list(self.meta.get("unreliable_gps", []))


def load_race(folder: str | Path) -> Race:
    """Load a race folder written by ``racepath simulate`` (or ``pipeline.simulate.write_race``)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RacepathError(f"{folder}: not a race folder (no such directory)")
    for name in FILES:
        if not (folder / name).is_file():
            raise RacepathError(f"{folder}: not a race folder: missing {name}")
    meta = read_yaml(folder / "meta.yaml")
    try:
        telemetry = pd.read_parquet(folder / "telemetry.parquet")
        truth = pd.read_parquet(folder / "truth.parquet")
        truth_highrate = pd.read_parquet(folder / "truth_highrate.parquet")
        passages = pd.read_csv(folder / "passages.csv", dtype={"gate_id": str})
    except (OSError, ValueError) as exc:
        raise RacepathError(f"{folder}: cannot read a table: {exc}") from None
    return Race(folder, load_track(folder / "gates.yaml"), telemetry, truth, truth_highrate, passages, meta)
