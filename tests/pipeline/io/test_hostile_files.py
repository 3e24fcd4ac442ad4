"""Hostile and broken human-written files: one RacepathError naming the file, quickly, never a hang."""

from __future__ import annotations

import pytest
import yaml

from pipeline.errors import RacepathError
from pipeline.io.strict_yaml import MAX_BYTES, read_yaml
from pipeline.io.telemetry import load_telemetry
from pipeline.io.track import default_track_path, load_track
from tests.support.bounded import time_limit

DEFAULT = default_track_path().read_text()


def _bomb(levels: int = 9, width: int = 9) -> str:
    """A flow list of anchors a0..a{levels}, each a list of ``width`` aliases of the previous:
    a few hundred bytes that expand to width**levels values (nine of nine: 387 million)."""
    items = ['&a0 ["lol"]'] + [f"&a{k} [{', '.join([f'*a{k - 1}'] * width)}]" for k in range(1, levels + 1)]
    return "[" + ", ".join(items) + "]"


@pytest.mark.parametrize("key", ["laps", "pylon_height", "order"])
def test_alias_bomb_in_a_gates_value_is_refused_at_once(tmp_path, key):
    """Before: the bomb was expanded when the error message printed it (a hang or a MemoryError)."""
    data = yaml.safe_load(DEFAULT)
    data.pop(key, None)
    path = tmp_path / "gates.yaml"
    path.write_text(f"{key}: {_bomb()}\n" + yaml.safe_dump(data, sort_keys=False))
    with time_limit(5), pytest.raises(RacepathError, match=r"gates\.yaml: aliases expand"):
        load_track(path)


def test_alias_bomb_in_a_column_map_column_is_refused_at_once(tmp_path):
    path = tmp_path / "map.yaml"
    path.write_text(f"columns:\n  time: {{column: {_bomb()}}}\n")
    with time_limit(5), pytest.raises(RacepathError, match=r"map\.yaml: aliases expand"):
        load_telemetry(tmp_path / "t.csv", load_track(default_track_path()), columns=path)


def test_small_legitimate_aliases_still_load(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("p: &p {north: 1, east: 2}\nq: [*p, *p, *p]\n")
    assert read_yaml(path)["q"] == [{"north": 1, "east": 2}] * 3


def test_deep_nesting_is_refused_not_a_recursion_error(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("[" * 5000 + "]" * 5000)
    with time_limit(5), pytest.raises(RacepathError, match="deep.yaml"):
        read_yaml(path)


def test_huge_gates_file_is_refused_by_its_size_before_parsing(tmp_path):
    """Before: a 10 MB gates.yaml (100 000 gates) was still parsing after 60 s."""
    gate = "  - {id: G%d, pylons: [{north: %d, east: 0}, {north: %d, east: 15}]}\n"
    path = tmp_path / "gates.yaml"
    gates = "".join(gate % (i, i, i) for i in range(100_000))
    path.write_text("origin: {lat: 1, lon: 2}\norder: [G0]\ngates:\n" + gates)
    assert path.stat().st_size > MAX_BYTES
    with time_limit(2), pytest.raises(RacepathError, match=r"gates\.yaml: \d+ bytes, larger"):
        load_track(path)


@pytest.mark.parametrize("name", ["gates.yaml", "camera.yaml", "clip.json"])
def test_undecodable_bytes_name_the_file(tmp_path, name):
    """Before: ``internal error: UnicodeDecodeError`` without the file's name."""
    path = tmp_path / name
    path.write_bytes(b"track: caf\xe9\n\xff\xfe\x00binary")
    with pytest.raises(RacepathError, match=rf"{name}: not UTF-8 text \(byte 0xe9 at offset 10\)"):
        read_yaml(path)


@pytest.mark.parametrize("laps", [0, 51, 1_000_000_000])
def test_laps_outside_1_to_50_are_refused_like_the_laps_option(tmp_path, laps):
    """Before: ``laps: 1000000000`` passed and ``racepath vision`` then exhausted the memory."""
    path = tmp_path / "gates.yaml"
    path.write_text(DEFAULT.replace("laps: 2", f"laps: {laps}", 1))
    expect = rf"gates\.yaml: top level: key 'laps' must be an integer from 1 to 50, got {laps}"
    with pytest.raises(RacepathError, match=expect):
        load_track(path)


def test_more_gates_than_a_course_has_are_refused(tmp_path):
    gate = "  - {id: G%d, pylons: [{north: %d, east: 0}, {north: %d, east: 15}]}\n"
    path = tmp_path / "gates.yaml"
    gates = "".join(gate % (i, 30 * i, 30 * i) for i in range(51))
    path.write_text("origin: {lat: 1, lon: 2}\norder: [G0]\ngates:\n" + gates)
    with pytest.raises(RacepathError, match=r"gates\.yaml: top level: 51 gates, more than a course has \(at most 50\)"):
        load_track(path)


@pytest.mark.parametrize("csv,message", [
    ("skip_rows: -5", "key 'skip_rows' must be a count of lines"),
    ("comment: ''", "key 'comment' must be one character"),
    ("decimal: ',,'", "key 'decimal' must be one character"),
    ("delimiter: ''", "key 'delimiter' must be one character"),
    ("{delimiter: ',', decimal: ','}", "'delimiter' and 'decimal' must differ"),
])  # fmt: skip
def test_csv_options_pandas_would_refuse_or_ignore_name_the_map_and_key(tmp_path, csv, message):
    """Before: ``skip_rows: -5`` was ignored silently and ``comment: ""`` gave pandas' raw message."""
    path = tmp_path / "map.yaml"
    body = csv if csv.startswith("{") else "{" + csv + "}"
    path.write_text(f"csv: {body}\ncolumns: {{time: t}}\n")
    (tmp_path / "t.csv").write_text("t\n0\n")
    with pytest.raises(RacepathError, match=rf"map\.yaml: csv: {message}"):
        load_telemetry(tmp_path / "t.csv", load_track(default_track_path()), columns=path)


@pytest.mark.parametrize("edit,message", [
    (("maneuver_after: high_g_turn", "maneuver_after: [high_g_turn]"), "key 'maneuver_after' = \\['high_g_turn'\\]"),
    (("laps: 2", "laps: 1" + "0" * 400), "key 'laps' must be an integer from 1 to 50, got 1000"),
    (("pylon_height: 25.0", "pylon_height: 1" + "0" * 400), "key 'pylon_height' = 1000.*out of range"),
])  # fmt: skip
def test_values_the_fuzzer_found_give_an_error_not_a_type_or_overflow_error(tmp_path, edit, message):
    """Found by tests/fuzz: a list where a name was expected (TypeError: unhashable type) and an
    integer past the float range (OverflowError) escaped as internal errors."""
    path = tmp_path / "gates.yaml"
    assert edit[0] in DEFAULT
    path.write_text(DEFAULT.replace(*edit, 1))
    with pytest.raises(RacepathError, match=message):
        load_track(path)


def test_a_list_as_a_column_map_unit_is_an_error_naming_the_map(tmp_path):
    path = tmp_path / "map.yaml"
    path.write_text("columns:\n  time: {column: T, unit: [ms]}\n")
    with pytest.raises(RacepathError, match=r"map\.yaml: columns\.time: unknown unit \['ms'\]"):
        load_telemetry(tmp_path / "t.csv", load_track(default_track_path()), columns=path)


def test_a_key_holding_a_line_break_gives_a_one_line_error(tmp_path):
    """Found by tests/fuzz: an unknown key '\\n' printed a line break into the one-line error."""
    path = tmp_path / "gates.yaml"
    path.write_text('"\\n": 1\n' + DEFAULT)
    with pytest.raises(RacepathError) as info:
        load_track(path)
    assert "\n" not in str(info.value) and "unknown key '\\n'" in str(info.value)


def test_a_fixes_file_with_an_absurd_speed_is_an_error_not_an_overflow(tmp_path):
    """Found by tests/fuzz: speed 1e200 overflowed (OverflowError) in the covariance of read_fixes."""
    from pipeline.io.fixes import read_fixes

    path = tmp_path / "fixes.csv"
    path.write_text("time,gate_id,lap,speed,sigma_time\n4.0,G1,1,1e200,0.01\n")
    with pytest.raises(RacepathError, match=r"fixes\.csv: row 2: a value is not finite"):
        read_fixes(path, load_track(default_track_path()), lambda t: 80.0)
