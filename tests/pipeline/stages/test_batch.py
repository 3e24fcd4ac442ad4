"""racepath batch on a LocalCluster of 2 workers: flights, a broken one, a Monte Carlo race, resume."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import chi2

from pipeline import cli
from pipeline.errors import RacepathError
from pipeline.io.manifest import read_manifest
from pipeline.io.telemetry import load_telemetry, write_telemetry
from pipeline.io.track import load_track
from pipeline.stages.batch import _guarded, tasks_of
from pipeline.stages.batch_report import consistency_frame
from tests.support.vision_race import race  # noqa: F401  (session fixture)

WINDOWS = ((0.0, 12.0), (10.0, 22.0), (20.0, 32.0))


@pytest.fixture(scope="module")
def manifest(race, tmp_path_factory):  # noqa: F811
    """Three 12 s stretches of the seed-1 race as flights, one flight whose log is not a log, one MC race."""
    folder = tmp_path_factory.mktemp("batch")
    frame = load_telemetry(race / "telemetry.csv", load_track(race / "gates.yaml")).to_frame()
    for i, (a, b) in enumerate(WINDOWS):
        write_telemetry(frame[(frame["time"] >= a) & (frame["time"] < b)], folder / f"f{i}.csv")
    (folder / "broken.csv").write_text("time,ax\n0,1\n")
    flights = [{"name": f"flight-{i}", "telemetry": f"f{i}.csv", "gates": str(race / "gates.yaml"),
                "variants": ["filter1"]} for i in range(3)]
    flights.insert(2, {"name": "broken", "telemetry": "broken.csv", "variants": ["filter1"]})
    text = json.dumps({"flights": flights, "monte_carlo": {"seeds": [5], "laps": 1, "variants": ["filter1"]}})
    (folder / "manifest.yaml").write_text(text)  # JSON is YAML
    return folder


@pytest.fixture(scope="module")
def first_run(manifest):
    rc = cli.main(["batch", str(manifest / "manifest.yaml"), "--out", str(manifest / "out"), "--workers", "2"])
    return rc, {p.parent.name: p.stat().st_mtime_ns for p in (manifest / "out").glob("*/batch.json")}


def test_every_good_flight_runs_and_the_broken_one_is_one_clear_error(manifest, first_run):
    rc, done = first_run
    assert rc == 3  # some tasks failed, the others finished
    assert set(done) == {"flight-0", "flight-1", "flight-2", "mc-default-5"}
    errors = pd.read_csv(manifest / "out" / "batch_errors.csv")
    assert list(errors["name"]) == ["broken"]
    assert "broken.csv" in errors["error"].iloc[0] and "internal error" not in errors["error"].iloc[0]
    summary = pd.read_csv(manifest / "out" / "batch_summary.csv")
    assert set(summary["name"]) == {"flight-0", "flight-1", "flight-2", "mc-default-5"}
    for i in range(3):
        assert (manifest / "out" / f"flight-{i}" / "report.md").is_file()


def test_the_monte_carlo_race_is_scored_against_its_truth(manifest, first_run):
    result = json.loads((manifest / "out" / "mc-default-5" / "batch.json").read_text())
    v = result["variants"]["filter1"]
    assert v["rmse_horizontal"] > 0 and 0 <= v["ellipse099_coverage"] <= 1 and v["diverged"] is False
    assert len(v["nees"]) >= 30 and "gps" in v["nis"]  # a 1 Hz NEES grid over the ~42 s lap
    cons = pd.read_csv(manifest / "out" / "batch_consistency.csv")
    assert cons.loc[0, "races"] == 1 and cons.loc[0, "anees_band_lo"] < 3 < cons.loc[0, "anees_band_hi"]
    report = (manifest / "out" / "batch_report.md").read_text()
    assert "Consistency" in report and "| broken |" in report


def test_a_second_run_resumes_without_running_finished_tasks_again(manifest, first_run):
    _, before = first_run
    rc = cli.main(["batch", str(manifest / "manifest.yaml"), "--out", str(manifest / "out"), "--workers", "1"])
    assert rc == 3
    after = {p.parent.name: p.stat().st_mtime_ns for p in (manifest / "out").glob("*/batch.json")}
    assert after == before  # nothing rewritten
    assert "4 ok (4 already done" in (manifest / "out" / "batch_report.md").read_text()


@pytest.mark.parametrize(("text", "message"), [
    ("flights: [{name: a}]", r"flight 1: 'telemetry' is required"),
    ("flights: [{name: a, telemetry: t.csv, colour: red}]", r"flight 1: unknown key\(s\) colour"),
    ("flights: [{name: a, telemetry: t.csv}, {name: a, telemetry: u.csv}]", r"name\(s\) given twice: a"),
    ("flights: [{name: ../up, telemetry: t.csv}]", r"must be letters, digits"),
    ("monte_carlo: {seeds: {from: 1, count: 20000}}", r"count must be a whole number in 1\.\.10000"),
    ("monte_carlo: {seeds: [1], fixes: video}", r"fixes: 'truth' or 'none'"),
    ("monte_carlo: {seeds: [1], sim_noise: datasheet}",
     r"monte_carlo\.sim_noise: 'specs' or 'scenario', got 'datasheet'"),
    ("runs: []", r"needs 'flights'"),
])
def test_a_bad_manifest_names_the_file_and_the_entry(tmp_path, text, message):
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(RacepathError, match=message):
        read_manifest(path)


def test_a_csv_manifest_resolves_paths_beside_it(tmp_path):
    (tmp_path / "m.csv").write_text("name,telemetry,video_offset,laps\nr1,logs/a.csv,auto,2\nr2,/abs/b.csv,,\n")
    m = read_manifest(tmp_path / "m.csv")
    assert m.flights[0] == {"name": "r1", "telemetry": tmp_path / "logs" / "a.csv", "video_offset": "auto", "laps": 2}
    assert m.flights[1] == {"name": "r2", "telemetry": Path("/abs/b.csv")}


def test_the_monte_carlo_draws_the_sensors_from_the_specs_unless_told(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("monte_carlo: {seeds: [1]}")
    assert read_manifest(path).monte_carlo.sim_noise == "specs"
    path.write_text("monte_carlo: {seeds: [1], sim_noise: scenario}")
    (task,) = tasks_of(read_manifest(path))
    assert task[1]["sim_noise"] == "scenario"


def test_a_race_done_with_the_other_noise_runs_again(tmp_path):
    """Resume keys on the noise: a result of the scenario's noise (or of before the key) is not a specs race."""
    calls = []

    def work(folder):
        calls.append(folder.name)
        return {"sim_noise": spec["sim_noise"]}

    spec = {"name": "mc-default-1", "sim_noise": "scenario"}
    (tmp_path / "mc-default-1").mkdir()
    (tmp_path / "mc-default-1" / "batch.json").write_text(json.dumps({"name": "mc-default-1", "status": "ok"}))
    assert _guarded("race", spec, str(tmp_path), work, same={"sim_noise": "scenario"})["resumed"]  # before the key
    spec["sim_noise"] = "specs"
    assert _guarded("race", spec, str(tmp_path), work, same={"sim_noise": "scenario"}).get("resumed") is None
    assert _guarded("race", spec, str(tmp_path), work, same={"sim_noise": "scenario"})["resumed"]
    assert calls == ["mc-default-1"]


def _race(name, sim_noise, nees, nis_mean, n):
    return {"name": name, "kind": "race", "status": "ok", "scenario_name": "default", "sim_noise": sim_noise,
            "variants": {"filter3": {"nees": nees, "nis": {"ahrs": {"mean": nis_mean, "n": n, "dof": 4}}}}}


def test_the_consistency_table_gives_nis_per_dof_in_its_band_and_the_noise_source():
    """Two races, AHRS NIS sums 4.0 and 4.4 over 4 dof and 1000 samples each: 1.05 per dof, band chi2(8000)/8000."""
    cons = consistency_frame([_race("a", "specs", [3.0, 2.0], 4.0, 1000), _race("b", "specs", [3.0, 4.0], 4.4, 1000)])
    row = cons.iloc[0]
    assert row["sim_noise"] == "specs" and row["anees_mean"] == pytest.approx(3.0)
    assert row["nis_ahrs_per_dof"] == pytest.approx(1.05)
    lo, hi = chi2.ppf([0.005, 0.995], 8000) / 8000
    assert (row["nis_ahrs_band_lo"], row["nis_ahrs_band_hi"]) == pytest.approx((lo, hi))
    assert not row["nis_ahrs_inside"]  # 1.05 is above 1 + 2.58 sqrt(2 / 8000) = 1.041
    mixed = consistency_frame([_race("a", "specs", [3.0], 4.0, 10), _race("b", "scenario", [3.0], 4.0, 10)])
    assert mixed.iloc[0]["sim_noise"] == "scenario+specs"


def test_the_anees_is_split_into_the_fault_free_and_the_jammed_seconds():
    """Two races; second 1 is jammed in race a only, second 2 in both: each second's races of one kind averaged."""
    a = _race("a", "specs", [3.0, 30.0, 60.0], 4.0, 10)
    b = _race("b", "specs", [1.0, 5.0, 40.0], 4.0, 10)
    a["variants"]["filter3"]["nees_jammed"] = [False, True, True]
    b["variants"]["filter3"]["nees_jammed"] = [False, False, True]
    row = consistency_frame([a, b]).iloc[0]
    assert row["anees_mean"] == pytest.approx((2.0 + 17.5 + 50.0) / 3)  # every second, both races
    assert row["anees_clean"] == pytest.approx((2.0 + 5.0) / 2)  # second 0: both races; second 1: race b
    assert row["anees_clean_seconds"] == 2 and row["anees_jammed_seconds"] == 2
    assert row["anees_jammed"] == pytest.approx((30.0 + 50.0) / 2)
    lo1, hi1 = chi2.ppf([0.005, 0.995], 3) / 1  # second 1 of the clean kind: one race
    assert lo1 <= 5.0 <= hi1 and row["anees_clean_inside"] == pytest.approx(1.0)
    assert row["anees_jammed_inside"] == pytest.approx(0.0)  # 30 and 50 are above their bands
    old = consistency_frame([_race("a", "specs", [3.0], 4.0, 10)]).iloc[0]  # a race recorded before the flags
    assert np.isnan(old["anees_clean"]) and np.isnan(old["anees_jammed"])
