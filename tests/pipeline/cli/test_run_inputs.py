"""racepath run without a video, with a fixes file, with an estimated video offset."""

import re
import shutil

import numpy as np
import pandas as pd
import pytest

from pipeline import cli
from pipeline.io.telemetry import load_telemetry, write_telemetry
from pipeline.io.track import load_track
from pipeline.stages.record import rrd_rows
from tests.support.vision_race import FIXTURES, race  # noqa: F401  (session fixture)


def _run(args, capsys):
    try:
        rc = cli.main(["run", *map(str, args), "--jobs", "1"])
    except SystemExit as exc:  # argparse's own usage errors
        rc = exc.code
    return rc, capsys.readouterr()


def test_telemetry_only_runs_the_variants_without_camera_fixes(race, tmp_path, capsys):  # noqa: F811
    out = tmp_path / "out"
    rc, cap = _run(["--telemetry", race / "telemetry.csv", "--gates", race / "gates.yaml", "--out", out,
                    "--variants", "filter1", "filter1_g"], capsys)
    assert rc == 0, cap.err
    report = (out / "report.md").read_text()
    assert "no video: telemetry only" in report and "'+ G' variants were skipped" in report
    assert sorted(p.name for p in (out / "estimates").iterdir()) == ["filter1.parquet"]
    assert not (out / "fixes.csv").exists()
    assert "no gate passage to evaluate it at" in cap.out  # not an empty table header
    for name in ("pilot_sheet.md", "path.geojson", "path.kml", "path.gpx", "path.csv"):
        assert (out / name).is_file()
    assert rrd_rows(out / "racepath.rrd")["/report/pilot_sheet"] == 1  # the sheet is in the recording too


def test_a_fixes_file_of_timed_passages_feeds_the_camera_variants(race, tmp_path, capsys):  # noqa: F811
    passages = pd.read_csv(race / "passages.csv", dtype={"gate_id": str})
    timed = passages[["time", "gate_id", "lap"]].assign(sigma_time=0.002)  # a timing system's passages
    timed.to_csv(tmp_path / "timed.csv", index=False)
    out = tmp_path / "out"
    rc, cap = _run(["--telemetry", race / "telemetry.csv", "--gates", race / "gates.yaml", "--out", out,
                    "--fixes", tmp_path / "timed.csv", "--variants", "filter1_g"], capsys)
    assert rc == 0, cap.err
    used = pd.read_csv(out / "fixes.csv", dtype={"gate_id": str})
    assert len(used) == len(passages) and np.allclose(used["time"], passages["time"])
    track = load_track(race / "gates.yaml")
    centre = np.array([track.gate(g).centre[:2] for g in used["gate_id"]])
    assert np.allclose(used[["north", "east"]], centre)  # no lateral offset given: the gate centre...
    widths = np.array([track.gate(g).width for g in used["gate_id"]])
    assert np.allclose(used["cov_nn"] + used["cov_ee"] - (used["speed"] * 0.002) ** 2, widths**2 / 12)  # ...+- w^2/12
    assert "fixes file" in (out / "report.md").read_text()


@pytest.mark.parametrize(("rows", "message"), [
    ("time,gate_id,lap\n10.0,G99,1\n", r"row 2: gate_id 'G99' is not a gate"),
    ("time,gate_id,lap\n10.0,G1,7\n", r"row 2: .*lap a whole number in 1\.\.2"),
    ("time,gate\n10.0,G1\n", r"missing column\(s\) gate_id, lap"),
    ("time,gate_id,lap\nnan,G1,1\n", r"row 2: time must be finite"),
])
def test_a_bad_fixes_file_is_one_clear_error_and_nothing_written(race, tmp_path, capsys, rows, message):  # noqa: F811
    bad = tmp_path / "bad.csv"
    bad.write_text(rows)
    rc, cap = _run(["--telemetry", race / "telemetry.csv", "--gates", race / "gates.yaml", "--out", tmp_path / "o",
                    "--fixes", bad, "--variants", "filter1_g"], capsys)
    assert rc == 2 and str(bad) in cap.err
    assert re.search(message, cap.err)
    assert not (tmp_path / "o").exists()


def test_camera_and_offset_need_a_video(race, tmp_path, capsys):  # noqa: F811
    rc, cap = _run(["--telemetry", race / "telemetry.csv", "--out", tmp_path / "o", "--video-offset", "1.5"], capsys)
    assert rc == 2 and "need --video" in cap.err
    rc, cap = _run(["--telemetry", race / "telemetry.csv", "--out", tmp_path / "o", "--video", "x.mp4",
                    "--video-offset", "nan"], capsys)
    assert rc == 2 and "must be finite" in cap.err


def test_a_clip_cut_at_an_unknown_offset_is_synchronised(race, tmp_path, capsys):  # noqa: F811
    """The high-g-turn clip without its sidecar, against one lap of the log on a clock 1234.5 s ahead."""
    track = load_track(race / "gates.yaml")
    frame = load_telemetry(race / "telemetry.csv", track).to_frame()
    lap1 = frame[frame["time"] < 41.0].assign(time=lambda f: f["time"] + 1234.5)
    write_telemetry(lap1, tmp_path / "tel.csv")
    clip = tmp_path / "clip.mp4"
    shutil.copyfile(FIXTURES / "high_g_turn.mp4", clip)
    out = tmp_path / "out"
    rc, cap = _run(["--telemetry", tmp_path / "tel.csv", "--gates", race / "gates.yaml", "--out", out,
                    "--video", clip, "--camera", FIXTURES / "high_g_turn.json", "--variants", "filter1"], capsys)
    assert rc == 0, cap.err
    line = next(ln for ln in (out / "report.md").read_text().splitlines() if "video offset" in ln)
    offset = float(line.split("video offset:")[1].split("s")[0])
    assert "estimated" in line
    assert abs(offset - (-15.0 - 1234.5)) < 0.004  # the clip starts at t = 15 s of the race
