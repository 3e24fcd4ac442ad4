"""Commands a new user gets wrong in the first hour: one line, exit 2, before the minutes of work."""

from __future__ import annotations

from pipeline.cli import main


def _run(capsys, argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err.strip().splitlines()


def test_a_monte_carlo_study_with_an_unknown_variant_fails_before_its_races(tmp_path, capsys):
    """Before: the cluster started and every race failed the same way after its simulation (15-30 s each)."""
    manifest = tmp_path / "mc.yaml"
    manifest.write_text("monte_carlo:\n  seeds: [1, 2]\n  laps: 1\n  variants: [filter99]\n")
    code, err = _run(capsys, ["batch", manifest, "--out", tmp_path / "out", "--workers", "1"])
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"racepath batch: error: {manifest}: monte_carlo: unknown variant(s) filter99"), err
    assert not (tmp_path / "out").exists()


def test_a_monte_carlo_study_with_a_missing_scenario_fails_before_its_races(tmp_path, capsys):
    manifest = tmp_path / "mc.yaml"
    manifest.write_text("monte_carlo:\n  seeds: [1]\n  scenarios: {a: nosuch.yaml}\n")
    code, err = _run(capsys, ["batch", manifest, "--out", tmp_path / "out"])
    assert code == 2 and len(err) == 1 and f"{tmp_path / 'nosuch.yaml'}: cannot read" in err[0], err


def test_a_spec_noise_study_whose_specs_cannot_make_the_sensors_fails_before_its_races(tmp_path, capsys):
    """sim_noise specs (the default) builds each race's simulated sensors from the specs; gusts with no
    correlation length are valid specs for a filter but cannot be simulated.  Before: every race failed so."""
    (tmp_path / "specs.yaml").write_text("wind_gust: 2.0\nwind_gust_length: 0\n")
    manifest = tmp_path / "mc.yaml"
    manifest.write_text("monte_carlo:\n  seeds: [1, 2]\n  laps: 1\n  sensors: specs.yaml\n")
    code, err = _run(capsys, ["batch", manifest, "--out", tmp_path / "out", "--workers", "1"])
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"racepath batch: error: {manifest}: monte_carlo: sensor specs: wind_gust_length"), err
    assert not (tmp_path / "out").exists()


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys):
    """Before: ``--scheduler`` with a wrong address was an internal OSError / ValueError."""
    manifest = tmp_path / "m.yaml"
    manifest.write_text("flights:\n  - {name: a, telemetry: t.csv}\n")
    code, err = _run(capsys, ["batch", manifest, "--out", tmp_path / "out", "--scheduler", "foo://nowhere"])
    assert code == 2 and err[-1].startswith("racepath batch: error: --scheduler foo://nowhere: cannot reach"), err


def test_batch_checks_its_output_folder_like_every_command(tmp_path, capsys):
    manifest = tmp_path / "m.yaml"
    manifest.write_text("flights:\n  - {name: a, telemetry: t.csv}\n")
    code, err = _run(capsys, ["batch", manifest, "--out", "/proc/racepath-x"])
    assert code == 2 and len(err) == 1 and "cannot write in /proc" in err[0], err


def test_a_log_shorter_than_the_initial_fit_is_refused_before_any_work(tmp_path, capsys):
    """Before: "no variant could be estimated (see the messages above)" after the (minutes of) vision, the
    reason in a line about "the log's piece between IMU gaps"."""
    import numpy as np
    import pandas as pd

    t = np.arange(0.0, 1.5, 0.02)
    log = pd.DataFrame({"time": t, "ax": 0.0, "ay": 0.0, "az": -9.81, "p": 0.0, "q": 0.0, "r": 0.0,
                        "baro_alt": 20.0, "tas": 80.0, "gps_lat": np.nan, "gps_lon": np.nan})
    log.loc[::10, "gps_lat"], log.loc[::10, "gps_lon"] = 24.4539 + 1e-5 * t[::10], 54.3773
    path = tmp_path / "short.csv"
    log.to_csv(path, index=False)
    code, err = _run(capsys, ["run", "--telemetry", path, "--out", tmp_path / "out", "--variants", "filter1"])
    assert code == 2 and len(err) == 1, err
    assert "the IMU spans 1.48 s (0.00 to 1.48 s); the estimation needs at least 2 s" in err[0], err
    assert not (tmp_path / "out").exists()


def test_vision_columns_without_telemetry_is_refused(tmp_path, capsys):
    """Before: the column map was ignored without a word and the vision ran without telemetry."""
    code, err = _run(capsys, ["vision", "--video", tmp_path / "v.mp4", "--columns", tmp_path / "acme.yaml",
                              "--out", tmp_path / "out"])
    assert code == 2 and err == ["racepath vision: error: --columns needs --telemetry: it maps the columns of that log"]
    assert not (tmp_path / "out").exists()
