"""Every invalid gates.yaml gives its own clear error naming the file, the gate and the key."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from pipeline.cli import main as cli_main
from pipeline.errors import RacepathError
from pipeline.io.track import default_track_path, load_track

DEFAULT = yaml.safe_load(default_track_path().read_text())


def _write(tmp_path, data, name="gates.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _gate(data, gid):
    return next(g for g in data["gates"] if g["id"] == gid)


def _unknown_gate_key(d):
    _gate(d, "G3")["colur"] = "red"


def _unknown_top_key(d):
    d["lapz"] = 3


def _unknown_pylon_key(d):
    _gate(d, "G2")["pylons"][0]["height"] = 30.0


def _missing_pylon(d):
    _gate(d, "G2")["pylons"].pop()


def _missing_pylons_key(d):
    del _gate(d, "G6")["pylons"]


def _half_geodetic_pylon(d):
    del _gate(d, "G4")["pylons"][1]["lon"]


def _wrong_type_height(d):
    _gate(d, "G4")["height"] = "tall"


def _wrong_type_laps(d):
    d["laps"] = "two"


def _wrong_type_lat(d):
    _gate(d, "G7")["pylons"][0]["lat"] = "24.45N"


def _wrong_type_id(d):
    _gate(d, "G8")["id"] = ["G8"]


def _latitude_out_of_range(d):
    _gate(d, "G5")["pylons"][0]["lat"] = 124.4629281


def _origin_latitude_out_of_range(d):
    d["origin"]["lat"] = -91.0


def _duplicate_id(d):
    _gate(d, "G7")["id"] = "G6"


def _order_unknown_gate(d):
    d["order"] = d["order"] + ["G10"]


def _order_repeats_gate(d):
    d["order"] = d["order"] + ["G1"]


def _pylons_too_close(d):
    pylons = _gate(d, "G8")["pylons"]
    pylons[1] = {"lat": pylons[0]["lat"], "lon": pylons[0]["lon"] + 1.0e-5}  # ~1.0 m east at 24.5 deg N


def _pylon_both_forms(d):
    _gate(d, "G9")["pylons"][0]["north"] = 10.0


def _pylon_far_away(d):
    _gate(d, "G9")["pylons"][0]["lat"] += 1.0  # a one-degree typo: 111 km


def _unknown_maneuver(d):
    _gate(d, "G4")["maneuver_after"] = "barrel_roll"


INVALID = [
    (_unknown_gate_key, r"gate 'G3': unknown key 'colur'"),
    (_unknown_top_key, r"top level: unknown key 'lapz'"),
    (_unknown_pylon_key, r"gate 'G2' pylon 1: unknown key 'height'"),
    (_missing_pylon, r"gate 'G2': missing pylon: key 'pylons' needs exactly 2 pylons, got 1"),
    (_missing_pylons_key, r"gate 'G6': missing key 'pylons'"),
    (_half_geodetic_pylon, r"gate 'G4' pylon 2: a geodetic pylon needs both 'lat' and 'lon'"),
    (_wrong_type_height, r"gate 'G4': key 'height' must be a number, got str 'tall'"),
    (_wrong_type_laps, r"top level: key 'laps' must be an integer from 1 to 50, got 'two'"),
    (_wrong_type_lat, r"gate 'G7' pylon 1: key 'lat' must be a number, got str"),
    (_wrong_type_id, r"gate #8: key 'id' must be a string, got list"),
    (_latitude_out_of_range, r"gate 'G5' pylon 1: key 'lat' = 124.4629281 out of range \[-90.0, 90.0\]"),
    (_origin_latitude_out_of_range, r"origin: key 'lat' = -91.0 out of range"),
    (_duplicate_id, r"gate 'G6': duplicate gate id"),
    (_order_unknown_gate, r"order: names unknown gate 'G10'"),
    (_order_repeats_gate, r"order: gate 'G1' appears twice in one lap"),
    (_pylons_too_close, r"gate 'G8': pylons only 1.0\d m apart \(minimum 2.0 m\)"),
    (_pylon_both_forms, r"gate 'G9' pylon 1: give either 'lat'/'lon' or 'north'/'east', not both"),
    (_pylon_far_away, r"gate 'G9': pylon 11\d.\d km from the origin"),
    (_unknown_maneuver, r"gate 'G4': key 'maneuver_after' = 'barrel_roll'"),
]


@pytest.mark.parametrize(("mutate", "message"), INVALID, ids=[m.__name__.strip("_") for m, _ in INVALID])
def test_each_invalid_track_raises_its_own_message_naming_file_gate_and_key(tmp_path, mutate, message):
    data = copy.deepcopy(DEFAULT)
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(RacepathError, match=message) as info:
        load_track(path)
    assert str(info.value).startswith(f"{path}: ")


def test_invalid_messages_are_all_different():
    assert len({m for _, m in INVALID}) == len(INVALID)


def test_yaml_key_given_twice_is_an_error_not_silently_the_last(tmp_path):
    text = default_track_path().read_text().replace("laps: 2", "laps: 2\nlaps: 3", 1)
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    with pytest.raises(RacepathError, match=r"dup.yaml: line \d+: .*key 'laps' given twice"):
        load_track(path)


def test_empty_and_unparsable_files_name_the_file(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(RacepathError, match=r"empty.yaml: empty file"):
        load_track(empty)
    broken = tmp_path / "broken.yaml"
    broken.write_text("gates: [\n")
    with pytest.raises(RacepathError, match=r"broken.yaml: .*not valid YAML"):
        load_track(broken)
    with pytest.raises(RacepathError, match=r"missing.yaml: cannot read"):
        load_track(tmp_path / "missing.yaml")


def test_local_north_east_pylons_give_the_same_geometry_as_geodetic_ones(tmp_path):
    track = load_track(default_track_path())
    data = copy.deepcopy(DEFAULT)
    for g in data["gates"]:
        ned = track.gate(g["id"]).pylons
        g["pylons"] = [{"north": float(p[0]), "east": float(p[1])} for p in ned]
    local = load_track(_write(tmp_path, data))
    for gid in track.order:
        assert np.allclose(local.gate(gid).pylons, track.gate(gid).pylons, atol=1e-9)
        assert np.allclose(local.normal(gid), track.normal(gid))


def test_gate_normals_point_along_the_course_from_previous_to_next_gate():
    track = load_track(default_track_path())
    n = len(track.order)
    for i, gid in enumerate(track.order):
        prev_c = track.gate(track.order[i - 1]).centre[:2]
        next_c = track.gate(track.order[(i + 1) % n]).centre[:2]
        assert track.normal(gid) @ (next_c - prev_c) > 0.0
        along = track.gate(gid).line[1] - track.gate(gid).line[0]
        assert abs(track.normal(gid) @ along) < 1e-9 * np.linalg.norm(along)


def test_gates_cli_exits_nonzero_with_one_line_and_no_traceback(tmp_path, capsys):
    data = copy.deepcopy(DEFAULT)
    _duplicate_id(data)
    path = _write(tmp_path, data)
    assert cli_main(["gates", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("racepath gates: error: ") and "duplicate gate id" in err


def test_gates_cli_prints_every_gate_of_the_default_track(capsys):
    assert cli_main(["gates"]) == 0
    out = capsys.readouterr().out
    track = load_track(default_track_path())
    for gid in track.order:
        assert f"\n{gid:>6} " in out


def test_the_example_in_the_docs_is_a_valid_track(tmp_path):
    import re

    text = (default_track_path().parent / "docs" / "gates.md").read_text()
    path = tmp_path / "example.yaml"
    path.write_text(re.search(r"```yaml\n(.*?)```", text, re.S).group(1))
    track = load_track(path)
    assert track.order == ("G1", "G2", "G3") and track.gate("G2").height == 20.0
    assert 12.0 <= track.gate("G3").width <= 15.0  # the mixed lat/lon + north/east gate is a real gate
