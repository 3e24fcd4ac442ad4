"""Map exports and the pilot's sheet, read back with standard parsers and checked against the estimate."""

import json
from types import SimpleNamespace
from xml.etree import ElementTree as ET

import numpy as np
import pandas as pd
import pytest

from pipeline.io.exports import GPX_NS, KML_NS, write_exports
from pipeline.stages.flight_path import PREFERENCE, passages, passages_frame, path_frame
from pipeline.stages.pilot_sheet import write_pilot_sheet
from tests.support import synthetic


def gate_path(trk, rate=50.0, speed=80.0, reach=30.0):
    """Straight through every gate of the race along its flight direction, 20 m up, lateral offset
    +1 m (right); passages at the midpoints of the straight legs."""
    pts, passes = [], []
    for lap, gid in trk.sequence():
        c, n = trk.gate(gid).centre, trk.normal(gid)
        right = np.array([-n[1], n[0]])
        for d in (-reach, reach):
            pts.append([*(c[:2] + d * n + right), -20.0])
        passes.append((lap, gid))
    pts = np.array(pts)
    t_nodes = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1) / speed)]) + 1.0
    t = np.arange(0.0, t_nodes[-1] + 1.0, 1.0 / rate)
    ned = np.stack([np.interp(t, t_nodes, pts[:, i]) for i in range(3)], axis=1)
    times = 0.5 * (t_nodes[0::2] + t_nodes[1::2])
    return t, ned, SimpleNamespace(lap=[p[0] for p in passes], gate_id=[p[1] for p in passes], time=times)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    rng = np.random.default_rng(4)
    trk = synthetic.track()
    t, ned, truth = gate_path(trk)
    tel = synthetic.telemetry(t, ned, rng)
    est = synthetic.fake_estimates(t, ned)["smoother3_g"]
    path = path_frame(est, trk, tel)
    frame = passages_frame(passages(path, trk))
    out = tmp_path_factory.mktemp("exports")
    write_exports(out, path, frame, trk, est.variant.label)
    return trk, est, path, frame, truth, out


def _back_to_ned(trk, lon_lat_alt):
    a = np.asarray(lon_lat_alt, float)
    return trk.origin.to_ned(a[:, 1], a[:, 0], a[:, 2])


def _on_path(est, ned, times):
    return np.abs(ned - est.position_at(times)).max()


def test_passages_of_the_path_are_the_race_sequence(flown):
    trk, _, _, frame, truth, _ = flown
    assert list(zip(frame["lap"], frame["gate_id"], strict=True)) == list(zip(truth.lap, truth.gate_id, strict=True))
    # the fake estimate is the path + 3 m north + 0.1 m noise: times within 3 m / 80 m/s, 20 m up
    assert np.allclose(frame["time"], truth.time, atol=3.5 / 80.0)
    assert np.allclose(frame["height"], 20.0, atol=0.5)
    assert np.all(np.abs(frame["lateral"] - 1.0) < 3.5)


def test_geojson_is_rfc7946_and_its_line_is_the_estimate(flown):
    trk, est, path, frame, _, out = flown
    doc = json.loads((out / "path.geojson").read_text())
    assert doc["type"] == "FeatureCollection" and "crs" not in doc  # RFC 7946: WGS84 lon/lat only, no crs
    line = doc["features"][0]
    assert line["type"] == "Feature" and line["geometry"]["type"] == "LineString"
    coords = line["geometry"]["coordinates"]
    assert all(len(c) == 3 and -180 <= c[0] <= 180 and -90 <= c[1] <= 90 for c in coords)
    times = np.array(line["properties"]["time"])
    assert len(times) == len(coords) and np.all(np.diff(times) > 0)
    assert _on_path(est, _back_to_ned(trk, coords), times) < 0.01  # 8 decimals of a degree ~ 1 mm
    points = [f for f in doc["features"] if f["geometry"]["type"] == "Point"]
    assert len(points) == len(trk.gates) + len(frame)


def test_kml_has_a_folder_per_lap_with_absolute_3d_lines(flown):
    trk, est, path, frame, _, out = flown
    root = ET.parse(out / "path.kml").getroot()
    ns = {"k": KML_NS}
    assert root.tag == f"{{{KML_NS}}}kml"
    folders = root.findall("k:Document/k:Folder", ns)
    names = [f.find("k:name", ns).text for f in folders]
    assert names[0] == "Gates" and "Lap 1" in names
    lines = root.findall(".//k:LineString", ns)
    assert all(ls.find("k:altitudeMode", ns).text == "absolute" for ls in lines)
    coords = np.concatenate([[[float(v) for v in c.split(",")] for c in ls.find("k:coordinates", ns).text.split()]
                             for ls in lines])
    ned = _back_to_ned(trk, coords)
    nearest = np.min(np.linalg.norm(ned[:, None, :] - path[["north", "east", "down"]].to_numpy()[None, ::5], axis=2),
                     axis=1)
    assert nearest.max() < 5.0  # every exported vertex lies on the estimated path (10 Hz of a 50 Hz path)


def test_gpx_is_version_1_1_with_timed_points_on_the_estimate(flown):
    trk, est, path, _, _, out = flown
    root = ET.parse(out / "path.gpx").getroot()
    ns = {"g": GPX_NS}
    assert root.tag == f"{{{GPX_NS}}}gpx" and root.get("version") == "1.1" and root.get("creator")
    assert [c.tag.split("}")[1] for c in root][:2] == ["metadata", "trk"]  # GPX 1.1 sequence order
    pts = root.findall("g:trk/g:trkseg/g:trkpt", ns)
    lla = np.array([[float(p.get("lon")), float(p.get("lat")), float(p.find("g:ele", ns).text)] for p in pts])
    times = pd.to_datetime([p.find("g:time", ns).text for p in pts], format="ISO8601")
    seconds = (times - pd.Timestamp("1970-01-01", tz="UTC")).total_seconds().to_numpy()
    assert [c.tag.split("}")[1] for c in pts[0]] == ["ele", "time"]
    assert _on_path(est, _back_to_ned(trk, lla), seconds) < 0.01


def test_csv_export_has_position_speed_attitude_and_ellipse(flown):
    _, est, path, _, _, out = flown
    csv = pd.read_csv(out / "path.csv")
    assert list(csv.columns[:4]) == ["time", "lat", "lon", "alt"]
    assert {"speed", "roll", "pitch", "yaw", "load_factor", "ellipse_major", "ellipse_minor"} <= set(csv.columns)
    assert len(csv) == len(est.time) and np.all(np.isfinite(csv.to_numpy()))
    # 0.99 ellipse of an isotropic 1.5 m sigma (the fake Smoother 3 + G): sqrt(chi2_2(0.99)) * 1.5 = 4.55 m
    assert np.allclose(csv["ellipse_major"], 4.55, atol=0.01)


def test_pilot_sheet_lists_every_passage_and_lap_time(tmp_path):
    rng = np.random.default_rng(5)
    trk = synthetic.track()
    t, ned, truth = gate_path(trk)
    tel = synthetic.telemetry(t, ned, rng)
    key = write_pilot_sheet(tmp_path, synthetic.fake_estimates(t, ned), trk, tel)
    assert key == PREFERENCE[0] == "smoother4_g"
    sheet = (tmp_path / "pilot_sheet.md").read_text()
    table = pd.read_csv(tmp_path / "pilot_passages.csv", dtype={"gate_id": str})
    assert len(table) == len(truth.time)
    assert np.allclose(table["split"].iloc[1:], np.diff(truth.time), atol=2 * 3.5 / 80.0)
    assert "## Lap times" in sheet and "Maximum load factor" in sheet and "pilot_map.png" in sheet
    assert (tmp_path / "pilot_map.png").stat().st_size > 10_000
    for f in ("path.geojson", "path.kml", "path.gpx", "path.csv"):
        assert (tmp_path / f).is_file()
