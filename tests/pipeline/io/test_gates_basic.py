"""The embedded default track loads and has the geometry the issue asks for."""

import numpy as np

from pipeline.io.track import default_track_path, load_track


def test_default_track_has_nine_gates_two_laps_realistic_widths():
    track = load_track(default_track_path())
    assert len(track.order) == 9 and track.laps == 2
    for gid in track.order:
        gate = track.gate(gid)
        assert 12.0 <= gate.width <= 15.0
        assert gate.height == 25.0
        assert np.isclose(np.linalg.norm(track.normal(gid)), 1.0)
    maneuvers = {track.gate(g).maneuver_after for g in track.order}
    assert {"high_g_turn", "vertical_turn"} <= maneuvers


def test_geodetic_ned_round_trip_below_one_millimetre_over_5_km():
    track = load_track(default_track_path())
    rng = np.random.default_rng(0)
    ned = rng.uniform([-5000, -5000, -300], [5000, 5000, 50], size=(200, 3))
    back = track.origin.to_ned(*track.origin.to_geodetic(ned).T)
    assert np.max(np.abs(back - ned)) < 1e-3


def test_atomic_write_leaves_no_partial_file_on_failure(tmp_path):
    import pytest

    from pipeline.io.atomic import atomic_path, write_text

    target = tmp_path / "out.txt"
    write_text(target, "first")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash mid-write")
    assert target.read_text() == "first"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_atomic_write_gives_the_mode_a_plain_open_would(tmp_path):
    import os

    from pipeline.io.atomic import write_text

    (tmp_path / "plain.txt").write_text("x")
    write_text(tmp_path / "atomic.txt", "x")
    assert os.stat(tmp_path / "atomic.txt").st_mode == os.stat(tmp_path / "plain.txt").st_mode
