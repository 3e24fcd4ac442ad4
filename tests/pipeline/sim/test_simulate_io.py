"""Race folder round trip, determinism for a seed, and one clear error per bad scenario key."""

from __future__ import annotations

import pandas as pd
import pytest

from pipeline import cli
from pipeline.errors import RacepathError
from pipeline.io.race_folder import load_race
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import TELEMETRY_COLUMNS, resolve_windows, simulate_race
from pipeline.sim.scenario import load_scenario, parse_scenario


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    base = tmp_path_factory.mktemp("races")
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        assert cli.main(["simulate", "--out", str(base / name), "--seed", str(seed), "--laps", "1"]) == 0
    return base


def test_same_seed_gives_byte_identical_csv_and_equal_tables(folders):
    a, b, c = folders / "a", folders / "b", folders / "c"
    for name in ("telemetry.csv", "passages.csv", "meta.yaml"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    for name in ("telemetry.parquet", "truth.parquet", "truth_highrate.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(a / name), pd.read_parquet(b / name))
    assert (a / "telemetry.csv").read_bytes() != (c / "telemetry.csv").read_bytes()


def test_load_race_reads_back_the_folder_in_the_contract(folders):
    race = load_race(folders / "a")
    assert tuple(race.telemetry.columns) == TELEMETRY_COLUMNS
    assert race.meta["seed"] == 3 and race.meta["laps"] == 1
    assert len(race.passages) == len(race.track.order)
    assert race.passages["gate_id"].tolist() == list(race.track.order)
    assert race.unreliable_gps and all(w["end"] > w["start"] for w in race.unreliable_gps)
    csv = pd.read_csv(folders / "a" / "telemetry.csv")
    pd.testing.assert_frame_equal(csv, race.telemetry, check_exact=False, rtol=1e-8)
    states = race.truth.drop(columns=[c for c in race.truth if c.startswith(("ahrs_err", "baro_drift"))])
    assert not states.isna().any().any()


def test_missing_race_file_is_one_clear_error(folders, tmp_path):
    with pytest.raises(RacepathError, match="missing truth.parquet"):
        (tmp_path / "telemetry.parquet").write_bytes((folders / "a" / "telemetry.parquet").read_bytes())
        load_race(tmp_path)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("gps:\n  noize: 3\n", "gps.noize"),
        ("imu:\n  accel_noise: abc\n", "imu.accel_noise"),
        ("trajectory:\n  speed: 300\n", "trajectory.speed"),
        ("wind:\n  steady: [1, 2]\n", "wind.steady"),
        ("gps:\n  unreliable:\n    bias_min: 300\n", "gps.unreliable.bias_max"),
        ("gps:\n  windows:\n    - {from_gate: G5, to_gate: G8, lap: 0}\n", "gps.windows[0].lap"),
        ("gps:\n  windows:\n    - {start: 5}\n", "gps.windows[0]"),
        ("ahrs:\n  noise: [0.1, 0.1, true]\n", "ahrs.noise[2]"),
        ("baro: 3\n", "baro"),
    ],
)
def test_bad_scenario_gives_one_error_naming_the_key(tmp_path, text, key):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(RacepathError) as exc:
        load_scenario(path)
    assert f"key '{key}'" in str(exc.value) and str(path) in str(exc.value)


def test_window_naming_an_unknown_gate_is_an_error_naming_the_key():
    track = load_track(default_track_path())
    sc = parse_scenario({"gps": {"windows": [{"from_gate": "G5", "to_gate": "G99", "lap": 1}]}})
    passages = pd.DataFrame({"lap": [1], "gate_id": ["G5"], "time": [10.0]})
    with pytest.raises(RacepathError, match=r"gps\.windows\[0\]\.to_gate"):
        resolve_windows(sc, track, passages, 30.0)


def test_cli_reports_a_bad_scenario_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("tas:\n  noise: -1\n")
    assert cli.main(["simulate", "--out", str(tmp_path / "x"), "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tas.noise" in err[0]
    assert not (tmp_path / "x").exists()


def test_laps_override_changes_the_number_of_passages():
    track = load_track(default_track_path())
    race = simulate_race(track, seed=1, laps=1)
    assert race.laps == 1 and set(race.passages["lap"]) == {1}
    assert [w.get("lap") for w in race.unreliable_gps] == [1]  # the lap-2 window does not apply
