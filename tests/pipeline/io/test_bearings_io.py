"""bearings.csv: one writer, one reader, bad input named by file and row."""

import numpy as np
import pytest

from pipeline.errors import RacepathError
from pipeline.io.bearings import FILE, read_bearings, write_bearings
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.bearings import bearings_from_truth
from pipeline.sim.race import simulate_race


@pytest.fixture(scope="module")
def table():
    track = load_track(default_track_path())
    race = simulate_race(track, seed=2, laps=1)
    return track, bearings_from_truth(race, np.random.default_rng(0))


def test_round_trip(tmp_path, table):
    track, t = table
    assert len(t) > 500 and set(t["pylon"]) == {0, 1}
    write_bearings(tmp_path, t)
    back = read_bearings(tmp_path / FILE, track)
    assert len(back) == len(t)
    assert np.allclose(back.select_dtypes("number").to_numpy(float), t.select_dtypes("number").to_numpy(float))


@pytest.mark.parametrize("column, value, message", [
    ("base_x", np.nan, "row 5: column 'base_x' is not a finite number"),
    ("top_y", 3.0, "row 5: ['top_x', 'top_y', 'top_z'] is not a unit ray"),
    ("sigma_along_top", 0.0, "row 5: the sigmas must be > 0"),
    ("pylon", 2, "row 5: 'pylon' must be 0 or 1"),
    ("gate_id", "G99", "row 5: unknown gate id"),
])  # fmt: skip
def test_a_bad_row_is_one_error_naming_file_and_row(tmp_path, table, column, value, message):
    track, t = table
    bad = t.copy()
    bad[column] = bad[column].astype(object)
    bad.loc[3, column] = value
    bad.to_csv(tmp_path / FILE, index=False)
    with pytest.raises(RacepathError) as err:
        read_bearings(tmp_path / FILE, track)
    assert str(tmp_path / FILE) in str(err.value) and message in str(err.value)


def test_a_non_finite_table_is_never_written(tmp_path, table):
    _, t = table
    bad = t.copy()
    bad.loc[0, "north"] = np.inf
    with pytest.raises(RacepathError):
        write_bearings(tmp_path, bad)
    assert not (tmp_path / FILE).exists()
