"""`racepath telemetry` and `racepath run` on logs as real loggers write them (docs/telemetry.md)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline import cli
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import simulate_race
from pipeline.sim.scenario import parse_scenario

COLS = [["ax", "ay", "az", "p", "q", "r"], ["roll", "pitch", "yaw"], ["baro_alt"], ["gps_lat", "gps_lon", "gps_alt"]]


@pytest.fixture(scope="module")
def field_log(tmp_path_factory):
    """12 s of a race, no pitot, one row per sensor message, rows late by a step, a 2 s logger dropout."""
    track = load_track(default_track_path())
    frame = simulate_race(track, parse_scenario({"gps": {"windows": []}}), seed=4, laps=1).telemetry
    frame = frame[(frame["time"] <= 12.0) & ~((frame["time"] > 5.0) & (frame["time"] < 7.0))]
    rows = pd.concat([frame.loc[frame[c].notna().all(axis=1), ["time", *c]] for c in COLS], ignore_index=True)
    rows = rows.sort_values("time", kind="stable").reset_index(drop=True)
    idx = np.arange(len(rows))
    idx[10::50], idx[11::50] = idx[11::50], idx[10::50]
    path = tmp_path_factory.mktemp("field") / "logger.csv"
    rows.iloc[idx].to_csv(path, index=False)
    return path


def test_telemetry_describes_the_log_and_says_the_pitot_is_absent(field_log, capsys):
    assert cli.main(["telemetry", str(field_log)]) == 0
    out = capsys.readouterr().out
    assert "tas    absent" in out and "largest gap 2.0" in out


def test_run_estimates_it_without_nan(field_log, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["run", "--telemetry", str(field_log), "--out", str(out), "--variants", "filter1",
                     "--jobs", "1"]) == 0
    est = pd.read_parquet(out / "estimates" / "filter1.parquet")
    assert np.isfinite(est.select_dtypes("number").to_numpy()).all()
    assert not ((est["time"] > 5.0) & (est["time"] < 7.0)).any()
