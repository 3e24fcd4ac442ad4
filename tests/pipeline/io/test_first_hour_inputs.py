"""Inputs a new user writes in the first hour (issue: bad input never gives a traceback).

Each test fails on the code before it: the input was read wrongly, accepted and ruined a run later, or
ended in an internal error."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import RacepathError
from pipeline.io.camera_file import camera_for_video, read_camera_file
from pipeline.io.columns import apply_column_map, parse_column_map
from pipeline.io.fixes import read_fixes
from pipeline.io.pylon_design import parse_design
from pipeline.io.sensor_specs import load_specs
from pipeline.io.strict_yaml import read_yaml
from pipeline.io.track import default_track_path, load_track
from tests.support.vision_race import FIXTURES

TRACK = load_track(default_track_path())


# --- YAML numbers ----------------------------------------------------------------------------------------

def test_exponent_numbers_read_as_numbers_in_every_yaml(tmp_path):
    """Before: PyYAML's YAML 1.1 read ``1e6``, ``2e-1`` and JSON's ``1e-05`` as strings, so ``gps_latency:
    2e-1`` was refused as "must be a non-negative number, got '2e-1'" and ``height: 2e1`` likewise."""
    path = tmp_path / "x.yaml"
    path.write_text("a: [1e6, 2e-1, 1.0e6, -1E+3, 1e-05, 1.5, 10, 1_000, .5, G1, 1e, '1e6']\n")
    assert read_yaml(path)["a"] == [1e6, 0.2, 1e6, -1e3, 1e-5, 1.5, 10, 1000, 0.5, "G1", "1e", "1e6"]
    specs = tmp_path / "specs.yaml"
    specs.write_text("gps_latency: 2e-1\n")
    assert load_specs(specs).gps_latency == 0.2
    gates = tmp_path / "gates.yaml"
    gates.write_text(default_track_path().read_text().replace("pylon_height: 25.0", "pylon_height: 2.5e1"))
    assert load_track(gates).gate("G1").height == 25.0


# --- sensor specs ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("key", ["gps", "baro", "tas", "ahrs_yaw", "gyro_noise_density", "innovation_gate",
                                 "gps_hdop_nominal"])
def test_sensor_noise_or_divisor_of_zero_is_refused(tmp_path, key):
    """Before: ``gps: 0`` etc. loaded, and ``racepath run`` ended in an internal ZeroDivisionError."""
    path = tmp_path / "specs.yaml"
    path.write_text(f"{key}: 0\n")
    with pytest.raises(RacepathError, match=rf"specs.yaml: key '{key}' must be > 0"):
        load_specs(path)


@pytest.mark.parametrize("key", ["gps_latency", "baro_drift", "gps_consistency_window", "wind_time_constant",
                                 "wind_gust_length",
                                 "gps_jammed"])
def test_zero_stays_allowed_where_it_means_off(tmp_path, key):
    path = tmp_path / "specs.yaml"
    path.write_text(f"{key}: 0\n")
    assert getattr(load_specs(path), key) == 0


def test_gps_latency_beyond_a_fix_period_is_refused(tmp_path):
    """Before: ``gps_latency: 100`` moved every fix 100 s before the flight: a run without GPS, rc 0."""
    path = tmp_path / "specs.yaml"
    path.write_text("gps_latency: 100\n")
    with pytest.raises(RacepathError, match="gps_latency' = 100 s, more than 1 s"):
        load_specs(path)
    path.write_text("gps_latency: 0.2\n")
    assert load_specs(path).gps_latency == 0.2


def test_ahrs_turn_full_must_exceed_its_onset(tmp_path):
    path = tmp_path / "specs.yaml"
    path.write_text("ahrs_turn_onset: 6\nahrs_turn_full: 2\n")
    with pytest.raises(RacepathError, match="ahrs_turn_full' = 2 g must exceed 'ahrs_turn_onset' = 6 g"):
        load_specs(path)


# --- column maps -------------------------------------------------------------------------------------------

def _raw():
    return pd.DataFrame({c: [0.0, 1.0] for c in ("time", "ax", "ay", "az", "p", "q", "r", "gps_lat", "gps_lon")})


def test_one_logger_column_read_as_two_contract_columns_is_refused():
    """Before: ``ax: ay`` (a typo for ``ax: AccX``) read the column 'ay' as both ax and ay, silently."""
    cmap = parse_column_map({"columns": {"ax": "ay"}}, "acme.yaml")
    with pytest.raises(RacepathError, match="acme.yaml: column 'ay' of log.csv would be read as both 'ax' and 'ay'"):
        apply_column_map(_raw(), cmap, "log.csv")
    cmap = parse_column_map({"columns": {"gps_lat": "Lat", "gps_lon": "Lat"}}, "acme.yaml")
    raw = _raw().rename(columns={"gps_lat": "Lat"}).drop(columns="gps_lon")
    with pytest.raises(RacepathError, match="'Lat' of log.csv would be read as both 'gps_lat' and 'gps_lon'"):
        apply_column_map(raw, cmap, "log.csv")


def test_a_map_that_swaps_two_columns_still_loads():
    swapped = apply_column_map(_raw().assign(ay=[5.0, 6.0]), parse_column_map({"columns": {"ax": "ay", "ay": "ax"}}),
                               "log.csv")
    assert swapped["ax"].tolist() == [5.0, 6.0] and swapped["ay"].tolist() == [0.0, 1.0]


# --- pylon design ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("bands", [[[0, 1]], [[0, 0.5], [0.5, 1]]])
def test_a_coloured_fabric_covered_in_white_is_refused(bands):
    """Before: loaded, and ``racepath vision`` ended in an internal OpenCV error (a walk 999 lengths long)."""
    with pytest.raises(RacepathError, match="white bands cover the whole height"):
        parse_design({"bands": bands}, "gates.yaml", "top level")
    assert parse_design({"bands": [[0, 0.9]]}, "gates.yaml", "top level").coloured_fraction() == pytest.approx(0.1)


# --- camera files ------------------------------------------------------------------------------------------

def _camera(tmp_path, **changes):
    data = json.loads((FIXTURES / "g1_g2.json").read_text())["camera"]
    data.update(changes)
    path = tmp_path / "cam.json"
    path.write_text(json.dumps(data))
    return path, data


def test_principal_point_outside_the_image_is_refused(tmp_path):
    """Before: accepted; the vision stage found nothing and said ``status: ok, 0 fixes``."""
    path, data = _camera(tmp_path)
    data["K"][0][2] = 2000.0
    path.write_text(json.dumps(data))
    with pytest.raises(RacepathError, match=r"principal point \(2000, .*\) lies outside"):
        read_camera_file(path)


def test_fx_and_fy_of_two_calibrations_are_refused(tmp_path):
    path, data = _camera(tmp_path)
    data["K"][1][1] = data["K"][0][0] / 10
    path.write_text(json.dumps(data))
    with pytest.raises(RacepathError, match="times as wide as high"):
        read_camera_file(path)


def test_lever_arm_in_millimetres_is_refused(tmp_path):
    path, _ = _camera(tmp_path, mount={"lever_arm": [-400.0, 0.0, -500.0]})
    with pytest.raises(RacepathError, match="farther than 10 m .*millimetres"):
        read_camera_file(path)
    path, _ = _camera(tmp_path, mount={"lever_arm": [-0.4, 0.0, -0.5]})
    assert np.allclose(read_camera_file(path).lever_arm, [-0.4, 0.0, -0.5])


def test_rolling_shutter_readout_longer_than_a_frame_is_refused(tmp_path):
    """Before: ``readout_time: 100`` (ms meant) was accepted."""
    video = FIXTURES / "g1_g2.mp4"
    path, _ = _camera(tmp_path, readout_time=30.0)
    with pytest.raises(RacepathError, match="readout_time 30 s is longer than a frame"):
        camera_for_video(video, path)
    path, _ = _camera(tmp_path, readout_time=0.02)
    assert camera_for_video(video, path).readout_time == 0.02


# --- camera fixes ------------------------------------------------------------------------------------------

def _fixes(tmp_path, rows):
    path = tmp_path / "fixes.csv"
    pd.DataFrame(rows, columns=["time", "gate_id", "lap"]).to_csv(path, index=False)
    return path


def test_a_gate_of_one_lap_twice_is_refused(tmp_path):
    """Before: both rows were used, the passage weighted twice."""
    path = _fixes(tmp_path, [(4.0, "G1", 1), (8.2, "G2", 1), (4.1, "G1", 1)])
    with pytest.raises(RacepathError, match=r"row 4: gate 'G1' of lap 1 again \(first on row 2\)"):
        read_fixes(path, TRACK, lambda t: 80.0)


def test_a_fix_outside_the_telemetry_is_refused(tmp_path):
    """Before: a fix after the log's end was read, and silently dropped by the estimation (no ê)."""
    path = _fixes(tmp_path, [(4.0, "G1", 1), (39.0, "G2", 1)])
    with pytest.raises(RacepathError, match=r"row 3: time 39.000 s lies outside the telemetry \(0.00 to 37.94 s\)"):
        read_fixes(path, TRACK, lambda t: 80.0, span=(0.0, 37.94))
    assert len(read_fixes(path, TRACK, lambda t: 80.0, span=(0.0, 40.0))) == 2


# --- tracks ------------------------------------------------------------------------------------------------

def test_a_track_with_spare_gates_gives_vision_a_course(tmp_path):
    """Before: a spare gate (in ``gates``, not in ``order``) had no normal, and every vision run (``racepath
    demo --gates`` of a one-gate lap of the default track) ended in an internal KeyError."""
    from pipeline.stages.vision import course_of_track

    path = tmp_path / "gates.yaml"
    path.write_text(default_track_path().read_text().replace("order: [G1, G2, G3, G4, G5, G6, G7, G8, G9]",
                                                             "order: [G1, G5]"))
    track = load_track(path)
    assert set(course_of_track(track).gates) == set(TRACK.gates)
    line = track.gate("G2").line
    along = (line[1] - line[0]) / np.linalg.norm(line[1] - line[0])
    assert np.allclose(track.normal("G2"), [-along[1], along[0]])  # the left-hand normal of its line


def test_a_log_without_gps_says_why_gps_is_needed():
    """Before: only "missing required columns 'gps_lat', 'gps_lon'", as for a naming problem."""
    from pipeline.io.telemetry import telemetry_from_frame

    frame = pd.DataFrame({c: [0.0, 0.02] for c in ("time", "ax", "ay", "az", "p", "q", "r", "baro_alt")})
    with pytest.raises(RacepathError, match="log.csv: missing required columns 'gps_lat', 'gps_lon' \\(no GPS: the "
                                            "filters start from its positions"):
        telemetry_from_frame(frame, TRACK, "log.csv")


def _tiny_log(tmp_path, text_of):
    frame = pd.DataFrame({"time": np.arange(0.0, 1.0, 0.02)})
    for c in ("ax", "ay", "p", "q", "r"):
        frame[c] = 0.01
    frame["az"], frame["baro_alt"] = -9.81, 20.0
    frame["gps_lat"], frame["gps_lon"] = 24.4539 + 1e-6 * np.arange(len(frame)), 54.3773
    path = tmp_path / "log.csv"
    path.write_text(text_of(frame.to_csv(index=False)))
    return path


def test_a_csv_with_a_space_after_each_comma_loads(tmp_path):
    """Before: "a, b" named the columns " ax", " ay", ...: "missing required columns 'ax', ..."."""
    from pipeline.io.telemetry import load_telemetry

    path = _tiny_log(tmp_path, lambda text: text.replace(",", ", "))
    assert len(load_telemetry(path, TRACK).imu) == 50


def test_a_title_line_above_the_header_is_named_as_such(tmp_path):
    """Before: the message blamed every contract column as missing, and added nothing else."""
    from pipeline.io.telemetry import load_telemetry

    path = _tiny_log(tmp_path, lambda text: "# ACME logger v2\n" + text)
    with pytest.raises(RacepathError, match="no column of the contract: a title or comment line above the header"):
        load_telemetry(path, TRACK)


def test_a_column_map_of_csv_options_alone_reads_a_file_with_the_contract_names(tmp_path):
    """Before: a ';'-separated log with decimal commas and the contract's names needed a dummy 'columns' entry
    ("key 'columns' must be a non-empty mapping"), and the map's csv mistakes were hidden behind that message."""
    from pipeline.io.telemetry import load_telemetry

    path = _tiny_log(tmp_path, lambda text: text.replace(",", ";").replace(".", ","))
    cmap = tmp_path / "eu.yaml"
    cmap.write_text("csv: {delimiter: ';', decimal: ','}\n")
    assert len(load_telemetry(path, TRACK, columns=cmap).imu) == 50
    cmap.write_text("csv: {delimiter: ab}\n")
    with pytest.raises(RacepathError, match="eu.yaml: csv: key 'delimiter' must be one character"):
        load_telemetry(path, TRACK, columns=cmap)


def test_passages_the_telemetry_does_not_cover_are_left_out_and_named():
    """Before: with a video overlapping the log in part, the vision wrote fixes after the log's end (39.0 and
    43.2 s for a log ending at 37.9 s), labelled as passages of lap 1."""
    from pipeline.io.bearings import empty_bearings
    from pipeline.io.fixes import empty_fixes
    from pipeline.stages.vision import within_telemetry

    fixes = pd.concat([empty_fixes(), pd.DataFrame({"time": [36.0, 39.01, 43.24], "gate_id": ["G9", "G1", "G2"],
                                                    "lap": [1, 1, 1]})], ignore_index=True)
    bearings = pd.concat([empty_bearings(), pd.DataFrame({"time": [35.0, 38.5], "gate_id": ["G9", "G1"]})],
                         ignore_index=True)
    kept, kept_b, note = within_telemetry(fixes, bearings, 0.0, 37.94)
    assert kept["gate_id"].tolist() == ["G9"] and kept_b["time"].tolist() == [35.0]
    assert note == "2 passage(s) outside the telemetry (0.00 to 37.94 s) left out: G1 at 39.01 s, G2 at 43.24 s"
    assert within_telemetry(kept, kept_b, 0.0, 37.94)[2] is None


def test_a_lap_of_only_its_start_gate_has_no_lap_time():
    """Before: a log ending at the start gate (or a one-gate lap) gave the pilot a lap time of 0.000 s."""
    from pipeline.stages.flight_path import lap_times

    frame = pd.DataFrame({"lap": [1, 1, 1, 2], "gate_id": ["G1", "G2", "G9", "G1"], "time": [4.0, 8.2, 35.0, 40.0]})
    laps = lap_times(frame, TRACK)
    assert laps["lap"].tolist() == [1] and laps["time"].tolist() == [36.0] and laps["complete"].tolist() == [True]
    assert lap_times(frame[frame["lap"] == 2], TRACK).empty
