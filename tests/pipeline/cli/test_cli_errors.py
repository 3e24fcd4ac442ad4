"""Bad input at the CLI: one clear line on stderr, a non-zero exit code, nothing written."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main


@pytest.fixture()
def files(tmp_path):
    """A well-formed telemetry file and a non-video, so each test breaks exactly one input."""
    t = np.arange(0.0, 2.0, 0.02)
    frame = pd.DataFrame({"time": t, "ax": 0.0, "ay": 0.0, "az": -9.8, "p": 0.0, "q": 0.0, "r": 0.0,
                          "roll": 0.0, "pitch": 0.0, "yaw": 0.0, "baro_alt": 20.0, "tas": 80.0,
                          "gps_lat": 24.4539 + 1e-5 * t, "gps_lon": 54.3773})
    frame.loc[frame.index % 10 != 0, ["gps_lat", "gps_lon"]] = np.nan
    tel = tmp_path / "telemetry.csv"
    frame.to_csv(tel, index=False)
    fake = tmp_path / "clip.mp4"
    fake.write_text("this is not a video")
    return tel, fake


def _run(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


@pytest.mark.parametrize("case", ["missing_telemetry", "not_a_video", "missing_video", "bad_variant",
                                  "bad_gates", "bad_jobs"])
def test_bad_run_input_gives_one_line_nonzero_exit_and_no_output(tmp_path, capsys, files, case):
    tel, fake = files
    out = tmp_path / "out"
    argv = ["run", "--telemetry", str(tel), "--video", str(fake), "--out", str(out)]
    expect = {"missing_telemetry": "nope.csv", "not_a_video": "clip.mp4", "missing_video": "missing.mp4",
              "bad_variant": "filter9", "bad_gates": "gates.yaml", "bad_jobs": "--jobs"}[case]
    if case == "missing_telemetry":
        argv[2] = str(tmp_path / "nope.csv")
    elif case == "missing_video":
        argv[4] = str(tmp_path / "missing.mp4")
    elif case == "bad_variant":
        argv += ["--variants", "filter1", "filter9"]
    elif case == "bad_gates":
        bad = tmp_path / "gates.yaml"
        bad.write_text("track: x\norigin: {lat: 95, lon: 0}\norder: [A]\ngates: []\n")
        argv += ["--gates", str(bad)]
    elif case == "bad_jobs":
        argv += ["--jobs", "0"]
    if case != "not_a_video":
        # a real video is not needed to reach the error; keep the fake one
        pass
    code, err = _run(capsys, argv)
    assert code != 0
    assert len(err) == 1 and err[0].startswith("racepath run: error:"), err
    assert expect in err[0]
    assert not out.exists()


@pytest.mark.parametrize("args,expect", [(["--size", "320by180"], "--size"), (["--size", "321x180"], "--size"),
                                         (["--laps", "0"], "--laps"), (["--variants", "filterX"], "filterX"),
                                         (["--sensors", "missing.yaml"], "missing.yaml")])
def test_bad_demo_input_gives_one_line_and_no_output(tmp_path, capsys, args, expect):
    out = tmp_path / "demo"
    code, err = _run(capsys, ["demo", "--out", str(out), *args])
    assert code != 0 and len(err) == 1 and err[0].startswith("racepath demo: error:") and expect in err[0], err
    assert not out.exists()
