"""Bad command-line values and output paths: one line, exit 2, before any work, nothing written."""

from __future__ import annotations

import pytest

from pipeline.cli import main
from tests.support.vision_race import FIXTURES

CLIP = FIXTURES / "g1_g2.mp4"
GATES = FIXTURES / "race" / "gates.yaml"


def _run(capsys, argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        code = exc.code
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "abc"])
@pytest.mark.parametrize("command", ["vision", "run"])
def test_video_offset_must_be_a_finite_number(tmp_path, capsys, command, value):
    """Before: ``--video-offset nan`` ran, leaked warnings and wrote a bare NaN into vision.json."""
    out = tmp_path / "out"
    argv = [command, "--video", CLIP, "--gates", GATES, "--out", out, f"--video-offset={value}"]
    if command == "run":
        argv += ["--telemetry", tmp_path / "t.csv"]
    code, err = _run(capsys, argv)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"racepath {command}: error: argument --video-offset") and value in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("flag", ["--start", "--end", "--fps", "--video-offset"])
def test_render_times_must_be_finite(tmp_path, capsys, flag):
    code, err = _run(capsys, ["render", "--race", tmp_path, "--out", tmp_path / "c.mp4", flag, "nan"])
    assert code == 2 and len(err) == 1 and flag in err[0], err
