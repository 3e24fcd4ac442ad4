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
