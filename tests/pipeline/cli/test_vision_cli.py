"""racepath vision: outputs, bad input (not a video, truncated, damaged, no gates), empty not fabricated."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd

from pipeline import cli
from pipeline.io.fixes import FIX_COLUMNS
from tests.support.vision_race import FIXTURES, race  # noqa: F401  (session fixture)


def _run(args, capsys):
    rc = cli.main(["vision", *map(str, args)])
    return rc, capsys.readouterr()


def _empty_fixes(out):
    csv = pd.read_csv(out / "fixes.csv")
    pq = pd.read_parquet(out / "fixes.parquet")
    return list(csv.columns) == list(FIX_COLUMNS) and len(csv) == 0 and len(pq) == 0


def test_clip_with_telemetry_writes_the_same_fixes_as_csv_and_parquet(tmp_path, capsys, race):  # noqa: F811
    out = tmp_path / "out"
    rc, cap = _run(["--video", FIXTURES / "g1_g2.mp4", "--gates", FIXTURES / "race" / "gates.yaml",
                    "--telemetry", race / "telemetry.csv", "--out", out], capsys)
    assert rc == 0, cap.err
    csv, pq = pd.read_csv(out / "fixes.csv"), pd.read_parquet(out / "fixes.parquet")
    assert list(csv.columns) == list(FIX_COLUMNS)
    assert list(csv.gate_id) == ["G1", "G2"] and list(csv.lap) == [1, 1]
    assert np.allclose(csv.select_dtypes("number"), pq.select_dtypes("number"), rtol=1e-8)
    assert np.all(np.isfinite(csv.select_dtypes("number")))
    report = json.loads((out / "vision.json").read_text())
    assert report["status"] == "ok" and report["frames_decoded"] == 181 and report["frames_failed"] == 0
    assert report["video_offset"] == -3.0  # from the clip's sidecar


def test_file_that_is_not_a_video_gives_one_clear_line_and_an_empty_set_of_fixes(tmp_path, capsys):
    bad = tmp_path / "clip.mp4"
    bad.write_text("time,ax,ay\n0,1,2\n" * 100)
    out = tmp_path / "out"
    rc, cap = _run(["--video", bad, "--out", out], capsys)
    assert rc == 2
    assert "clip.mp4: not a video" in cap.err and "empty set of fixes" in cap.err
    assert len(cap.err.strip().splitlines()) == 1
    assert _empty_fixes(out)
    assert json.loads((out / "vision.json").read_text())["status"] == "error"


def test_truncated_mp4_gives_a_clear_message_and_an_empty_set_of_fixes(tmp_path, capsys):
    data = (FIXTURES / "g1_g2.mp4").read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 3])
    out = tmp_path / "out"
    rc, cap = _run(["--video", cut, "--gates", FIXTURES / "race" / "gates.yaml", "--out", out], capsys)
    assert rc == 2 and "truncated MP4" in cap.err
    assert _empty_fixes(out)


def test_clip_without_gates_succeeds_with_an_empty_set_of_fixes(tmp_path, capsys):
    out = tmp_path / "out"
    rc, cap = _run(["--video", FIXTURES / "no_gate.mp4", "--gates", FIXTURES / "race" / "gates.yaml",
                    "--out", out], capsys)
    assert rc == 0
    assert "no gate passage" in cap.out
    assert _empty_fixes(out)


def test_damaged_frames_are_skipped_and_counted_in_the_report(tmp_path, capsys):
    src = FIXTURES / "no_gate.mp4"
    data = bytearray(src.read_bytes())
    start = data.find(b"mdat") + 8
    rng = np.random.default_rng(2)
    for frac in (0.25, 0.5, 0.75):
        off = start + int(frac * (len(data) - start - 4000))
        data[off : off + 400] = rng.integers(0, 256, 400, dtype=np.uint8).tobytes()
    bad = tmp_path / "damaged.mp4"
    bad.write_bytes(bytes(data))
    shutil.copyfile(FIXTURES / "no_gate.json", tmp_path / "damaged.json")
    out = tmp_path / "out"
    rc, cap = _run(["--video", bad, "--gates", FIXTURES / "race" / "gates.yaml", "--out", out], capsys)
    assert rc == 0, cap.err
    report = json.loads((out / "vision.json").read_text())
    assert report["frames_failed"] >= 1
    assert report["frames_decoded"] + report["frames_failed"] <= report["frames_expected"] == 121
    assert _empty_fixes(out)


def test_video_without_calibration_or_sidecar_gets_a_warning_naming_the_lens_assumed(tmp_path, capsys):
    bare = tmp_path / "bare.mp4"
    shutil.copy(FIXTURES / "no_gate.mp4", bare)  # no sidecar beside it
    rc, cap = _run(["--video", bare, "--gates", FIXTURES / "race" / "gates.yaml", "--out", tmp_path / "o1"], capsys)
    assert rc == 0, cap.err
    warning = [line for line in cap.out.splitlines() if "WARNING" in line]
    assert len(warning) == 1 and "bare.mp4 has no camera calibration" in warning[0]
    assert "fisheye, 110 deg horizontal field" in warning[0] and "--camera FILE" in warning[0]
    assert "WARNING" in json.loads((tmp_path / "o1" / "vision.json").read_text())["messages"][0]
    # the fixture with its sidecar (camera recorded by the renderer): no warning
    rc, cap = _run(["--video", FIXTURES / "no_gate.mp4", "--gates", FIXTURES / "race" / "gates.yaml",
                    "--out", tmp_path / "o2"], capsys)
    assert rc == 0 and "WARNING" not in cap.out


def test_run_takes_a_camera_file_and_names_it_when_it_is_broken(tmp_path, capsys, race):  # noqa: F811
    bad = tmp_path / "calib.yaml"
    bad.write_text("width: 640\nheight: 360\nmodel: pinhole\nK: [[1, 0]]\n")
    rc = cli.main(["run", "--telemetry", str(race / "telemetry.csv"), "--video", str(FIXTURES / "no_gate.mp4"),
                   "--gates", str(FIXTURES / "race" / "gates.yaml"), "--camera", str(bad),
                   "--out", str(tmp_path / "run")])
    cap = capsys.readouterr()
    errors = [line for line in cap.err.splitlines() if "error" in line]
    assert rc == 2 and len(errors) == 1 and "calib.yaml: not a camera calibration" in errors[0]
    assert not (tmp_path / "run").exists()  # nothing half written


def test_the_generic_detector_is_chosen_on_the_command_line_and_times_the_first_gate(tmp_path, capsys):
    """``--detector generic`` reaches the stage: without telemetry the paint-free detector times G1 of the fixture
    within 10 ms and the report names the detector."""
    out = tmp_path / "out"
    rc, cap = _run(["--video", FIXTURES / "g1_g2.mp4", "--gates", FIXTURES / "race" / "gates.yaml",
                    "--detector", "generic", "--out", out], capsys)
    assert rc == 0, cap.err
    report = json.loads((out / "vision.json").read_text())
    assert report["detector"] == "generic"
    truth = pd.read_csv(FIXTURES / "race" / "passages.csv").set_index(["gate_id", "lap"])
    fixes = pd.read_csv(out / "fixes.csv").set_index(["gate_id", "lap"])
    assert ("G1", 1) in fixes.index
    assert abs(fixes.loc[("G1", 1), "time"] - truth.loc[("G1", 1), "time"]) < 0.010


def test_an_unknown_detector_is_refused_with_the_choices(tmp_path, capsys):
    import pytest

    with pytest.raises(SystemExit) as exc:
        cli.main(["vision", "--video", str(FIXTURES / "g1_g2.mp4"), "--detector", "hough",
                  "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "generic" in err and "Traceback" not in err and not (tmp_path / "o").exists()
