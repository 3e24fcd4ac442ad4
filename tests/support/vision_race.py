"""Shared pytest fixture: the seed-1 race the video fixtures were rendered from (for its telemetry)."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline import cli

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


@pytest.fixture(scope="session")
def race(tmp_path_factory):
    """Re-simulate seed 1 (deterministic, ~4 s): the fixtures carry no telemetry, only passages.csv."""
    folder = tmp_path_factory.mktemp("race") / "seed1"
    assert cli.main(["simulate", "--out", str(folder), "--seed", "1"]) == 0
    ours = pd.read_csv(folder / "passages.csv")
    theirs = pd.read_csv(FIXTURES / "race" / "passages.csv")
    assert np.allclose(ours.time, theirs.time), "fixtures were rendered from another race: regenerate them"
    return folder
