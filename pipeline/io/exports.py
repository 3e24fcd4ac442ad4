"""Map exports of a flown path: GeoJSON (RFC 7946), KML 2.2 (Google Earth), GPX 1.1, CSV.

Input: the path table of :func:`pipeline.stages.flight_path.path_frame` (time, lat, lon,
alt, speed, attitude, 0.99 ellipse), the gate passages (lap per sample) and the track.
Coordinates: WGS84 longitude/latitude in degrees, altitude in metres above the ellipsoid
(the track origin's datum); times as ISO 8601 from ``epoch`` (the log's t = 0, UTC) when
given, else seconds in the properties only.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pandas as pd

from pipeline.io.atomic import write_table, write_text

KML_NS = "http://www.opengis.net/kml/2.2"
GPX_NS = "http://www.topografix.com/GPX/1/1"
DECIMATE_HZ = 10.0  # map exports at 10 Hz: 8 m between points at 80 m/s, finer than any map shows


def _decimate(path: pd.DataFrame) -> pd.DataFrame:
    t = path["time"].to_numpy()
    if len(t) < 3:
        return path
    keep = np.r_[True, np.diff(np.floor(t * DECIMATE_HZ)) > 0]
    keep[-1] = True
    return path[keep].reset_index(drop=True)


def _iso(epoch: datetime | None, t: float) -> str | None:
    return None if epoch is None else (epoch + timedelta(seconds=float(t))).isoformat().replace("+00:00", "Z")


def lap_of(times: np.ndarray, passages: pd.DataFrame) -> np.ndarray:
    """Lap number of each time: the lap of the last gate passage at or before it (0 before the first)."""
    ps = passages.sort_values("time")
    i = np.searchsorted(ps["time"].to_numpy(float), times, side="right")
    return np.where(i > 0, np.r_[0, ps["lap"].to_numpy(int)][i], 0)


def geojson(path: pd.DataFrame, passages: pd.DataFrame, track, variant: str, epoch=None) -> dict:
    p = _decimate(path)
    coords = np.column_stack([np.round(p["lon"], 8), np.round(p["lat"], 8), np.round(p["alt"], 2)]).tolist()
    features = [{
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coords},
        "properties": {"name": f"{track.name}: {variant}", "variant": variant,
                       "time": np.round(p["time"].to_numpy(float), 3).tolist(),
                       **({"start": _iso(epoch, p["time"].iloc[0])} if epoch is not None else {})},
    }]  # fmt: skip
    for gid, gate in track.gates.items():
        lla = track.origin.to_geodetic(gate.centre)
        features.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [
            round(float(lla[1]), 8), round(float(lla[0]), 8), round(float(lla[2]), 2)]},
            "properties": {"name": f"Gate {gid}", "gate_id": gid, "colour": gate.colour}})
    for r in passages.itertuples():
        lla = track.origin.to_geodetic(np.array([r.north, r.east, -r.height]))
        features.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [
            round(float(lla[1]), 8), round(float(lla[0]), 8), round(float(lla[2]), 2)]},
            "properties": {"name": f"{r.gate_id} lap {r.lap}", "gate_id": r.gate_id, "lap": int(r.lap),
                           "time": round(float(r.time), 4), "speed": round(float(r.speed), 2),
                           "lateral": round(float(r.lateral), 2)}})
    return {"type": "FeatureCollection", "features": features}


def _sub(parent, tag, text=None, ns=KML_NS, **attrib):
    el = ET.SubElement(parent, f"{{{ns}}}{tag}", attrib)
    if text is not None:
        el.text = str(text)
    return el


def _coord_text(lon, lat, alt) -> str:
    return " ".join(f"{a:.8f},{b:.8f},{c:.2f}" for a, b, c in zip(lon, lat, alt, strict=True))


def kml(path: pd.DataFrame, passages: pd.DataFrame, track, variant: str) -> ET.ElementTree:
    """KML 2.2: a folder of gate placemarks and one folder per lap with its 3-D line (absolute altitude)."""
    ET.register_namespace("", KML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = _sub(root, "Document")
    _sub(doc, "name", f"racepath: {track.name} ({variant})")
    style = _sub(doc, "Style", id="path")
    line = _sub(style, "LineStyle")
    _sub(line, "color", "ff00a5ff")
    _sub(line, "width", "3")
    gates = _sub(doc, "Folder")
    _sub(gates, "name", "Gates")
    for gid, gate in track.gates.items():
        pm = _sub(gates, "Placemark")
        _sub(pm, "name", f"Gate {gid}")
        _sub(pm, "description", f"{gate.colour} gate, width {gate.width:.1f} m")
        pt = _sub(pm, "Point")
        lla = track.origin.to_geodetic(gate.centre)
        _sub(pt, "coordinates", _coord_text([lla[1]], [lla[0]], [lla[2]]))
    p = _decimate(path)
    laps = lap_of(p["time"].to_numpy(), passages)
    for lap in np.unique(laps):
        seg = p[laps == lap]
        if len(seg) < 2:
            continue
        folder = _sub(doc, "Folder")
        _sub(folder, "name", "Before the first gate" if lap == 0 else f"Lap {lap}")
        pm = _sub(folder, "Placemark")
        _sub(pm, "name", f"path {'pre-start' if lap == 0 else f'lap {lap}'}")
        _sub(pm, "styleUrl", "#path")
        ls = _sub(pm, "LineString")
        _sub(ls, "altitudeMode", "absolute")
        _sub(ls, "coordinates", _coord_text(seg["lon"], seg["lat"], seg["alt"]))
        for r in passages[passages["lap"] == lap].itertuples():
            q = _sub(folder, "Placemark")
            _sub(q, "name", f"{r.gate_id} lap {r.lap}")
            _sub(q, "description", f"t {r.time:.3f} s, {r.speed:.1f} m/s, {r.height:.1f} m, bank {r.bank:.0f} deg, "
                                   f"lateral {r.lateral:+.1f} m, {r.load_factor:.1f} g")
            pt = _sub(q, "Point")
            _sub(pt, "altitudeMode", "absolute")
            lla = track.origin.to_geodetic(np.array([r.north, r.east, -r.height]))
            _sub(pt, "coordinates", _coord_text([lla[1]], [lla[0]], [lla[2]]))
    return ET.ElementTree(root)


def gpx(path: pd.DataFrame, track, variant: str, epoch: datetime | None) -> ET.ElementTree:
    """GPX 1.1: one track, one segment; ``time`` per point needs the log's epoch (1970 if unknown)."""
    ET.register_namespace("", GPX_NS)
    root = ET.Element(f"{{{GPX_NS}}}gpx", {"version": "1.1", "creator": "racepath"})
    meta = _sub(root, "metadata", ns=GPX_NS)
    _sub(meta, "name", f"{track.name} ({variant})", ns=GPX_NS)
    trk = _sub(root, "trk", ns=GPX_NS)
    _sub(trk, "name", variant, ns=GPX_NS)
    seg = _sub(trk, "trkseg", ns=GPX_NS)
    base = epoch or datetime(1970, 1, 1, tzinfo=UTC)
    for r in _decimate(path).itertuples():
        pt = _sub(seg, "trkpt", ns=GPX_NS, lat=f"{r.lat:.8f}", lon=f"{r.lon:.8f}")
        _sub(pt, "ele", f"{r.alt:.2f}", ns=GPX_NS)
        _sub(pt, "time", _iso(base, r.time), ns=GPX_NS)
    return ET.ElementTree(root)


def _write_xml(path: Path, tree: ET.ElementTree) -> None:
    ET.indent(tree)
    write_text(path, ET.tostring(tree.getroot(), encoding="unicode", xml_declaration=True) + "\n")


CSV_COLUMNS = ("time", "lat", "lon", "alt", "speed", "roll", "pitch", "yaw", "load_factor",
               "ellipse_major", "ellipse_minor", "ellipse_angle")


def write_exports(folder: str | Path, path: pd.DataFrame, passages: pd.DataFrame, track, variant: str,
                  epoch: datetime | None = None) -> list[Path]:
    """``path.geojson``, ``path.kml``, ``path.gpx``, ``path.csv`` in ``folder`` (atomically each)."""
    folder = Path(folder)
    out = [folder / f"path.{ext}" for ext in ("geojson", "kml", "gpx", "csv")]
    write_text(out[0], json.dumps(geojson(path, passages, track, variant, epoch)) + "\n")
    _write_xml(out[1], kml(path, passages, track, variant))
    _write_xml(out[2], gpx(path, track, variant, epoch))
    write_table(out[3], path[list(CSV_COLUMNS)])
    return out
