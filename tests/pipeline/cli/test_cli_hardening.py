"""Bad command-line values and output paths: one line, exit 2, before any work, nothing written."""

from __future__ import annotations

import pytest

from pipeline.cli import main
from tests.support.vision_race import FIXTURES, race  # noqa: F401  (session fixture)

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


def _existing_file(tmp_path):
    path = tmp_path / "taken"
    path.write_text("a file")
    return path


@pytest.mark.parametrize("case", ["out_is_a_file", "parent_is_a_file", "proc"])
def test_vision_checks_its_output_folder_before_decoding(tmp_path, capsys, case):
    """Before: ``vision --out <existing file>`` failed with an internal FileExistsError after decoding
    the whole video; ``--out /proc/x`` with FileNotFoundError."""
    out = {"out_is_a_file": _existing_file(tmp_path), "parent_is_a_file": _existing_file(tmp_path) / "x",
           "proc": "/proc/racepath-x"}[case]
    code, err = _run(capsys, ["vision", "--video", CLIP, "--gates", GATES, "--out", out])
    assert code == 2 and len(err) == 1 and err[0].startswith(f"racepath vision: error: --out {out}"), err
    assert not any(line.startswith("video ") for line in capsys.readouterr().err.splitlines())


@pytest.mark.parametrize("case", ["parent_is_a_file", "out_is_a_folder"])
def test_render_checks_its_output_file_before_rendering(tmp_path, capsys, case):
    out = _existing_file(tmp_path) / "x.mp4" if case == "parent_is_a_file" else tmp_path
    code, err = _run(capsys, ["render", "--race", tmp_path / "no-race", "--out", out])
    assert code == 2 and len(err) == 1 and f"--out {out}" in err[0], err


def test_run_checks_its_output_folder_before_the_vision_stage(tmp_path, capsys, race):  # noqa: F811
    out = "/proc/racepath-x"
    code, err = _run(capsys, ["run", "--telemetry", race / "telemetry.csv", "--video", CLIP, "--gates", GATES,
                              "--out", out, "--variants", "filter1"])
    assert code == 2 and err == [f"racepath run: error: --out {out}: cannot write in /proc: No such file or directory"]


def test_a_fresh_output_folder_is_not_created_by_the_check(tmp_path):
    from pipeline.io.atomic import check_output_folder

    check_output_folder(tmp_path / "a" / "b")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("case", ["offset_abc", "binary_sidecar", "binary_camera"])
def test_broken_sidecar_or_camera_file_names_the_file(tmp_path, capsys, case):
    """Before: ``internal error: UnicodeDecodeError`` (binary files) or ``ValueError`` (offset "abc")."""
    import json
    import shutil

    video = tmp_path / "clip.mp4"
    shutil.copy(CLIP, video)
    sidecar = json.loads(CLIP.with_suffix(".json").read_text())
    argv = ["vision", "--video", video, "--gates", GATES, "--out", tmp_path / "out"]
    if case == "offset_abc":
        sidecar["video_offset"] = "abc"
        bad = video.with_suffix(".json")
        bad.write_text(json.dumps(sidecar))
    else:
        bad = video.with_suffix(".json") if case == "binary_sidecar" else tmp_path / "cam.yaml"
        bad.write_bytes(bytes(range(256)) * 4)
        argv += [] if case == "binary_sidecar" else ["--camera", bad]
    code, err = _run(capsys, argv)
    assert code == 2 and len(err) == 1 and err[0].startswith(f"racepath vision: error: {bad}: "), err


def _vision(capsys, tmp_path, video, *extra):
    out = tmp_path / "out"
    code, err = _run(capsys, ["vision", "--video", video, "--gates", GATES, "--out", out, *extra])
    return code, err, out


def test_a_symlinked_video_takes_the_offset_of_its_real_files_sidecar(tmp_path, capsys, race):  # noqa: F811
    """Before: a video whose sidecar was not beside the path given (a symlink) silently got offset 0
    and the wrong gate. The sidecar reader resolves the link; the command says where the offset came from."""
    import json

    link = tmp_path / "elsewhere" / "link.mp4"
    link.parent.mkdir()
    link.symlink_to(CLIP)
    code, err, out = _vision(capsys, tmp_path, link, "--telemetry", race / "telemetry.csv")
    assert code == 0, err
    report = json.loads((out / "vision.json").read_text())
    assert report["video_offset"] == -3.0 and report["video_offset_source"] == f"sidecar {CLIP.with_suffix('.json')}"
    fixes = (out / "fixes.csv").read_text().splitlines()
    assert [line.split(",")[1] for line in fixes[1:]] == ["G1", "G2"]


def test_a_copy_without_sidecar_says_that_0_s_is_assumed(tmp_path, capsys):
    import shutil

    shutil.copy(CLIP, tmp_path / "copy.mp4")
    code, err, out = _vision(capsys, tmp_path, tmp_path / "copy.mp4")
    assert "0 s assumed" in capsys.readouterr().out or "0 s assumed" in (out / "vision.json").read_text()


@pytest.mark.parametrize("command", ["vision", "run"])
@pytest.mark.parametrize("offset", ["1000", "-1000"])
def test_video_and_telemetry_that_do_not_overlap_are_refused(tmp_path, capsys, race, command, offset):  # noqa: F811
    """Before: ``--video-offset 1000`` ran to the end, exit 0, "no gate passage found"."""
    out = tmp_path / "out"
    argv = [command, "--video", CLIP, "--gates", GATES, "--telemetry", race / "telemetry.csv", "--out", out,
            f"--video-offset={offset}"] + (["--variants", "filter1"] if command == "run" else [])
    code, err = _run(capsys, argv)
    assert code == 2 and len(err) == 1, err
    assert f"{CLIP}: the video spans telemetry time" in err[0] and "do not overlap" in err[0], err
    assert not out.exists()
