"""The simulated race folder: its one writer and one reader (docs/architecture.md, "Simulated race folder")."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import yaml

from pipeline.errors import RacepathError
from pipeline.io.atomic import write_table, write_text
from pipeline.io.strict_yaml import read_yaml
from pipeline.io.track import Track, load_track

FILES = ("telemetry.parquet", "truth.parquet", "truth_highrate.parquet", "passages.csv", "meta.yaml", "gates.yaml")


@dataclass
class Race:
    """A race folder in memory: the track, the raw telemetry table, the truth and the meta data."""

    folder: Path
    track: Track
    telemetry: pd.DataFrame  # the telemetry contract table (pipeline.io.telemetry loads it into Series)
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
    """Load a race folder written by ``racepath simulate`` (or :func:`write_race`)."""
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


def write_race(race, out_dir: str | Path) -> Path:
    """Write a simulated race (``pipeline.sim.race.SimulatedRace``) as a race folder, every file atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_table(out / "telemetry.csv", race.telemetry)
    write_table(out / "telemetry.parquet", race.telemetry)
    write_table(out / "truth.parquet", race.truth)
    write_table(out / "truth_highrate.parquet", race.truth_highrate)
    write_table(out / "passages.csv", race.passages)
    write_text(out / "meta.yaml", yaml.safe_dump(race.meta, sort_keys=False))
    source = Path(race.track.source)
    if not source.is_file():
        raise RacepathError(f"cannot copy the track: {source} is not a file")
    write_text(out / "gates.yaml", source.read_text())
    return out
