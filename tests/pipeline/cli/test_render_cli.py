"""racepath render: race folder in, clip + sidecar + truth out; bad input is one clear line."""

import json

import numpy as np
import pandas as pd
import pytest
import yaml

from pipeline.cli import main as cli

GATES = {
    "track": "one gate",
    "origin": {"lat": 24.4539, "lon": 54.3773, "alt": 2.0},
    "laps": 1,
    "order": ["G1"],
    "gates": [{"id": "G1", "colour": "red", "pylons": [{"north": 0.0, "east": -7.0}, {"north": 0.0, "east": 7.0}]}],
}


@pytest.fixture(scope="module")
def race(tmp_path_factory):
    """A straight level pass at 80 m/s, 20 m up, through a single gate at t = 1 s."""
    folder = tmp_path_factory.mktemp("race")
    (folder / "gates.yaml").write_text(yaml.safe_dump(GATES))
    t = np.arange(0.0, 1.5, 0.002)
    truth = pd.DataFrame({"time": t, "e0": 1.0, "e1": 0.0, "e2": 0.0, "e3": 0.0})
    truth["x_E"], truth["y_E"], truth["z_E"] = 80.0 * (t - 1.0), 0.0, -20.0
    truth.to_parquet(folder / "truth_highrate.parquet")
    return folder


def test_render_cli_writes_clip_sidecar_and_truth_on_the_offset_clock(race, tmp_path, capsys):
    out = tmp_path / "clip.mp4"
    code = cli(
        [
            "render",
            "--race",
            str(race),
            "--out",
            str(out),
            "--size",
            "160x90",
            "--fps",
            "10",
            "--video-offset",
            "0.37",
            "--end",
            "1.2",
            "--draft",
        ]
    )
    assert code == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["video_offset"] == 0.37 and meta["fps"] == 10 and (meta["width"], meta["height"]) == (160, 90)
    assert meta["frames"] == 16  # t = -0.37 ... 1.13 s (the camera starts before the logger)
    assert meta["camera"]["model"] == "fisheye"
    truth = pd.read_csv(tmp_path / "clip_truth.csv")
    np.testing.assert_allclose(truth["time"], truth["pts"] - 0.37, atol=1e-9)
    np.testing.assert_allclose(truth["pts"], truth["frame"] / 10, atol=1e-9)
    assert set(truth["gate_id"]) == {"G1"} and set(truth["index"]) == {0, 1}
    # the pylons grow as the gate approaches (t = 1 s), and are gone once it is passed
    heights = truth.groupby("frame")["y1"].max() - truth.groupby("frame")["y0"].min()
    assert heights.is_monotonic_increasing
    assert truth["time"].max() < 1.0
    assert "frames/s" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--race", "/nonexistent/race"], "not a race folder"),
        (["--start", "0.2", "--video-offset", "0.1"], "not both"),
        (["--size", "161x90"], "even"),
        (["--start", "9"], "outside the truth"),
        (["--crf", "-5"], "--crf must be a whole number from 0 to 51"),  # before: internal OverflowError
        (["--crf", "99"], "--crf must be a whole number from 0 to 51"),  # before: clamped silently by x264
    ],
)
def test_render_cli_rejects_bad_input_with_one_clear_line(race, tmp_path, capsys, args, message):
    base = {"--race": str(race), "--out": str(tmp_path / "c.mp4")}
    argv = ["render"]
    for k, v in base.items():
        if k not in args:
            argv += [k, v]
    assert cli(argv + args + ["--draft"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "c.mp4").exists()
