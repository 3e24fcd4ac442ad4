"""The vision stage on the renderer's fixture clips against their truth (issue 7's "must show").

Truth: the per-frame pylon boxes of each clip (``*_truth.csv``) and the simulator's true
gate-passage times (``race/passages.csv``, CG crossings).  The fixtures carry no telemetry;
the seed-1 race they were rendered from is re-simulated (deterministic, ~4 s) for the AHRS
attitude and GPS, and its passages are checked to be the fixtures' own.

Detection matching: a detection is a true positive when its box overlaps a truth box with
IoU >= 0.3.  The truth box bounds the whole pylon (white top, dark skirt: 14 % of the height
the detector does not segment) and the pylon before motion blur, and a 4-6 px wide far pylon
gains 1-2 px of 4:2:0 chroma bleed on each side: a correct detection of a thin pylon has an
IoU of only 0.4-0.6 with its truth box, so 0.5 would count correct detections as false.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pipeline.io.telemetry import load_telemetry
from pipeline.io.track import load_track
from pipeline.stages.vision import course_of_track, telemetry_inputs
from tests.support.vision_race import FIXTURES, race  # noqa: F401  (session fixture)
from vision.camera import Camera
from vision.stage import run_vision

CLIPS = ("g1_g2", "knife_edge_g3", "high_g_turn", "no_gate")
IOU_MATCH = 0.3
MIN_HEIGHT = 20.0  # [px] the "pylons taller than 20 px"


@pytest.fixture(scope="session")
def results(race):  # noqa: F811 - the session fixture imported from vision_race
    track = load_track(FIXTURES / "race" / "gates.yaml")
    attitude, gps = telemetry_inputs(load_telemetry(race / "telemetry.csv", track))
    course = course_of_track(track)
    out = {}
    for name in CLIPS:
        meta = json.loads((FIXTURES / f"{name}.json").read_text())
        camera = Camera.from_dict(meta["camera"])
        res = run_vision(FIXTURES / f"{name}.mp4", course, camera, meta["video_offset"], attitude, gps,
                         keep_detections=True)
        out[name] = (meta, res)
    return out


def _iou(a, b) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def _match_counts(meta, res):
    truth = pd.read_csv(FIXTURES / meta["truth"])
    tp = fp = hit = need = 0
    for frame, dets in res.detections.items():
        rows = truth[truth.frame == frame]
        boxes = rows[["x0", "y0", "x1", "y1"]].to_numpy()
        for d in dets:
            best = max((_iou(d.blob.box, b) for b in boxes), default=0.0)
            tp += best >= IOU_MATCH
            fp += best < IOU_MATCH
        tall = rows[(rows.y1 - rows.y0 > MIN_HEIGHT) & (rows.visible >= 0.5)]
        for b in tall[["x0", "y0", "x1", "y1"]].to_numpy():
            need += 1
            hit += any(_iou(d.blob.box, b) >= IOU_MATCH for d in dets)
    return tp, fp, hit, need


def test_detection_precision_at_least_095_and_recall_at_least_09_for_pylons_taller_than_20px(results):
    tp = fp = hit = need = 0
    for meta, res in results.values():
        a, b, c, d = _match_counts(meta, res)
        tp, fp, hit, need = tp + a, fp + b, hit + c, need + d
    assert need > 400 and tp > 400  # the clips hold enough pylons for the rates to mean something
    precision, recall = tp / (tp + fp), hit / need
    assert precision >= 0.95, f"precision {precision:.3f} ({fp} false of {tp + fp})"
    assert recall >= 0.9, f"recall {recall:.3f} ({need - hit} missed of {need})"


def _expected(meta):
    passages = pd.read_csv(FIXTURES / "race" / "passages.csv")
    return passages[(passages.time > meta["start"]) & (passages.time < meta["end"])]


def test_every_passage_found_none_false_with_its_gate_and_lap(results):
    for name, (meta, res) in results.items():
        expected = _expected(meta)
        got = [(f.lap, f.gate_id) for f in res.fixes]
        assert got == list(zip(expected.lap, expected.gate_id, strict=True)), name


def test_passage_time_rms_error_within_10ms_of_the_simulated_truth(results):
    errors = []
    for meta, res in results.values():
        expected = _expected(meta).set_index(["lap", "gate_id"])
        for f in res.fixes:
            errors.append(f.time - expected.loc[(f.lap, f.gate_id), "time"])
    assert len(errors) == 4
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert rms <= 0.010, f"passage time RMS {1e3 * rms:.2f} ms"


def test_fix_is_on_the_gate_line_with_the_lateral_offset_and_an_along_track_covariance(results):
    track = load_track(FIXTURES / "race" / "gates.yaml")
    for meta, res in results.values():
        expected = _expected(meta).set_index(["lap", "gate_id"])
        for f in res.fixes:
            gate, normal = track.gate(f.gate_id), track.normal(f.gate_id)
            offset = np.array([f.north, f.east]) - gate.centre[:2]
            assert abs(offset @ normal) < 1e-9  # on the gate line
            assert abs(f.lateral_offset) < 0.5 * gate.width  # between the pylons
            truth = expected.loc[(f.lap, f.gate_id)]
            assert abs(f.lateral_offset - truth.lateral) < 1.5  # metres: an 8th of the gate width
            along = normal @ f.cov @ normal
            assert np.isclose(along, (f.speed * f.sigma_time) ** 2)
            assert np.all(np.linalg.eigvalsh(f.cov) > 0)
            # the covariance covers the errors (3 sigma: 99.7 % per component for a Gaussian)
            right = np.array([-normal[1], normal[0]])
            assert abs(f.lateral_offset - truth.lateral) <= 3.0 * np.sqrt(right @ f.cov @ right)
            assert abs((f.time - truth.time) * f.speed) <= 3.0 * np.sqrt(along)


def test_clip_without_gate_passage_gives_no_fix(results):
    meta, res = results["no_gate"]
    assert res.fixes == [] and res.candidates == []
    assert res.stats.frames_decoded == meta["frames"] and res.stats.frames_failed == 0
    assert any("no gate passage" in m for m in res.messages)


def test_frame_indices_and_times_follow_the_pts_and_the_sidecar_offset(results):
    meta, res = results["g1_g2"]
    frames = np.array(sorted(res.frame_times))
    assert np.array_equal(frames, np.arange(meta["frames"]))
    times = np.array([res.frame_times[k] for k in frames])
    assert np.allclose(times, frames / meta["fps"] - meta["video_offset"], atol=1e-6)


def test_without_telemetry_a_clip_from_the_first_gate_gives_its_gates_by_colour_order(race):  # noqa: F811
    """No attitude, no GPS: the roll comes from the pylons (carried over frames whose pylons are cut by the
    border), the passages are placed in the race by colour order from the first gate: some passage is found
    (the red canopy edge used to lock the roll at 90 deg: none), each one its true gate, within 10 ms."""
    track = load_track(FIXTURES / "race" / "gates.yaml")
    meta = json.loads((FIXTURES / "g1_g2.json").read_text())
    res = run_vision(FIXTURES / "g1_g2.mp4", course_of_track(track), Camera.from_dict(meta["camera"]),
                     meta["video_offset"])
    truth = pd.read_csv(FIXTURES / "race" / "passages.csv").set_index(["gate_id", "lap"])
    found = [(f.gate_id, f.lap) for f in res.fixes]
    assert found and set(found) <= {("G1", 1), ("G2", 1)} and len(set(found)) == len(found)
    for f in res.fixes:
        assert abs(f.time - truth.loc[(f.gate_id, f.lap), "time"]) < 0.010  # the 10 ms


@pytest.mark.parametrize("name", ["knife_edge_g3", "high_g_turn"])
def test_telemetry_cropped_around_a_passage_still_gives_its_gate(race, tmp_path, name):  # noqa: F811
    """Issue 16 item 12: a log cut to the clip's seconds (+-1 s) starts and ends mid-course; its few
    seconds cannot reach the passage's gate from the race's first gate, so the association must not
    assume that the log covers the race (it gave 0 fixes).  The gate is the true one, in lap 1 (its
    true lap: nothing in a 5-s log tells laps apart, the earliest lap that fits is given)."""
    meta = json.loads((FIXTURES / f"{name}.json").read_text())
    track = load_track(FIXTURES / "race" / "gates.yaml")
    table = pd.read_csv(race / "telemetry.csv")
    cropped = tmp_path / "telemetry.csv"
    table[(table.time >= meta["start"] - 1.0) & (table.time <= meta["end"] + 1.0)].to_csv(cropped, index=False)
    attitude, gps = telemetry_inputs(load_telemetry(cropped, track))
    res = run_vision(FIXTURES / f"{name}.mp4", course_of_track(track), Camera.from_dict(meta["camera"]),
                     meta["video_offset"], attitude, gps)
    expected = _expected(meta)
    assert [(f.lap, f.gate_id) for f in res.fixes] == list(zip(expected.lap, expected.gate_id, strict=True))
    truth = expected.set_index("gate_id").time
    assert all(abs(f.time - truth[f.gate_id]) < 0.010 for f in res.fixes)
