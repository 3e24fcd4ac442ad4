"""Property-based fuzzing of every reader: a valid load or one RacepathError naming the file, never
another exception, never a hang (each example bounded in time), never a memory blow-up.

Readers: gates.yaml, telemetry CSV and Parquet, column maps, camera files, clip sidecars, fixes files.
Each starts from a valid file and mutates it (structure, values, types, text and bytes), plus
arbitrary YAML documents and bytes.  The whole suite runs in well under 60 s (examples per reader:
EXAMPLES; the derandomised seed keeps CI reproducible).
"""

from __future__ import annotations

import copy
import json
import math
import os
import resource
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.errors import RacepathError
from pipeline.io.bearings import read_bearings
from pipeline.io.camera_file import camera_for_video, read_camera_file
from pipeline.io.fixes import read_fixes
from pipeline.io.sidecar import read_sidecar, video_offset_for
from pipeline.io.telemetry import load_telemetry
from pipeline.io.track import default_track_path, load_track
from tests.support.bounded import time_limit
from vision.camera import Camera

# examples per reader in CI (RACEPATH_FUZZ_EXAMPLES=2000 for a deeper run)
EXAMPLES = int(os.environ.get("RACEPATH_FUZZ_EXAMPLES", "60"))
PER_EXAMPLE_S = 3.0  # a valid file of each kind loads in < 0.1 s; 30x leaves room for a loaded CI machine
MEMORY_LIMIT_MB = 500
FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
CLIP = FIXTURES / "g1_g2.mp4"
TRACK = load_track(default_track_path())
GATES = yaml.safe_load(default_track_path().read_text())
CAMERA = Camera.default((640, 360)).to_dict()
SIDECAR = json.loads(CLIP.with_suffix(".json").read_text())
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.fixture(scope="module", autouse=True)
def memory_bound():
    """Peak resident memory of the whole module stays within MEMORY_LIMIT_MB of where it started."""
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    yield
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - before
    assert grown < MEMORY_LIMIT_MB, f"peak memory grew by {grown:.0f} MB"


@pytest.fixture(scope="module")
def scratch():
    folder = Path(tempfile.mkdtemp(prefix="fuzz-"))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def check(path: Path, load) -> None:
    """``load()`` either succeeds or raises RacepathError naming ``path``; within PER_EXAMPLE_S."""
    try:
        with time_limit(PER_EXAMPLE_S):
            load()
    except RacepathError as exc:
        assert path.name in str(exc), f"the error does not name {path.name}: {exc}"
        assert "\n" not in str(exc).strip(), f"not one line: {exc!r}"


# --- generic mutations -----------------------------------------------------------------------------

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**12, 10**12), st.integers(),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
    st.sampled_from(["nan", "inf", "-1", "0", "1e308", "", "~", "yes", "2001-12-14", "G1", "blue"]),
)  # fmt: skip
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                        st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=12)


def _paths(data, prefix=()):
    """Every (path, container) to a value inside nested dicts/lists."""
    out = [prefix]
    if isinstance(data, dict):
        for k, v in data.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _paths(v, prefix + (i,))
    return out


@st.composite
def mutated(draw, base):
    """``base`` with a few of its values replaced, keys deleted or added anywhere in the tree."""
    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(data)
        path = draw(st.sampled_from(paths))
        if not path:
            if draw(st.booleans()):
                return draw(values)
            continue
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            parent[path[-1]] = draw(values)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.text(max_size=8))] = draw(values)
        else:
            parent.append(draw(values))
    return data


@st.composite
def text_edits(draw, text: str):
    """``text`` with a few characters deleted, inserted or replaced, or lines duplicated or dropped."""
    for _ in range(draw(st.integers(1, 4))):
        if not text:
            break
        i = draw(st.integers(0, len(text) - 1))
        kind = draw(st.sampled_from(["delete", "insert", "replace", "line"]))
        piece = draw(st.text(alphabet=st.sampled_from(list(":-[]{}&*!#,'\"\n \t0123456789.eE+x\x00\ufeff")),
                             min_size=1, max_size=4))
        if kind == "delete":
            text = text[:i] + text[i + len(piece):]
        elif kind == "insert":
            text = text[:i] + piece + text[i:]
        elif kind == "replace":
            text = text[:i] + piece + text[i + len(piece):]
        else:
            lines = text.splitlines(keepends=True)
            k = i % len(lines)
            text = "".join(lines[:k] + ([lines[k]] * draw(st.integers(0, 3))) + lines[k + 1:])
    return text


def yaml_documents(base):
    """Mutated structures, edited text of the valid file, arbitrary documents and arbitrary bytes."""
    text = yaml.safe_dump(base, sort_keys=False)
    return st.one_of(
        mutated(base).map(lambda d: yaml.safe_dump(d, sort_keys=False, allow_unicode=True).encode()),
        text_edits(text).map(lambda t: t.encode("utf-8", "surrogatepass")),
        values.map(lambda d: yaml.safe_dump(d).encode()),
        st.binary(max_size=300),
    )


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# --- gates.yaml ------------------------------------------------------------------------------------


@FUZZ
@given(doc=yaml_documents(GATES))
def test_gates_yaml_loads_or_names_the_file(scratch, doc):
    path = _write(scratch / "gates.yaml", doc)
    check(path, lambda: load_track(path))


# --- column maps -----------------------------------------------------------------------------------

COLUMN_MAP = {"description": "fuzz", "csv": {"delimiter": ";", "decimal": ",", "comment": "#", "skip_rows": 0},
              "columns": {"time": {"column": "T", "unit": "ms"}, "ax": {"column": "AX", "unit": "g", "scale": 1.0},
                          "az": {"column": "AZ", "scale": -9.80665, "offset": 0.0}, "roll": "R"}}
MAPPED_LOG = "T;AX;AZ;R\n0;0,0;1,0;0\n20;0,1;1,0;0\n"


@FUZZ
@given(doc=yaml_documents(COLUMN_MAP))
def test_column_maps_load_or_name_a_file(scratch, doc):
    path = _write(scratch / "map.yaml", doc)
    log = scratch / "mapped.csv"
    log.write_text(MAPPED_LOG)
    try:
        with time_limit(PER_EXAMPLE_S):
            load_telemetry(log, TRACK, columns=path)
    except RacepathError as exc:  # the map or the log (which lacks most contract columns) is named
        assert path.name in str(exc) or log.name in str(exc), str(exc)


# --- telemetry CSV and Parquet ---------------------------------------------------------------------


def _valid_log(n: int = 150) -> pd.DataFrame:
    t = np.arange(n) / 50.0
    frame = pd.DataFrame({"time": t, "ax": 0.3, "ay": 0.0, "az": -9.8, "p": 0.1, "q": 0.0, "r": 0.05,
                          "roll": 0.2, "pitch": 0.05, "yaw": 1.0, "baro_alt": 20.0 + t, "tas": 80.0,
                          "gps_lat": TRACK.origin.lat + 1e-5 * t, "gps_lon": TRACK.origin.lon, "gps_sats": 9.0})
    frame.loc[np.arange(n) % 10 != 0, ["gps_lat", "gps_lon", "gps_sats"]] = np.nan
    frame.loc[np.arange(n) % 2 != 0, ["baro_alt"]] = np.nan
    return frame


LOG = _valid_log()
cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70),
                  st.text(max_size=6), st.none(), st.booleans())


def _broken_column(draw, series: pd.Series) -> pd.Series:
    kind = draw(st.sampled_from(["cell", "column", "scale", "dtype"]))
    if kind == "cell" and len(series):
        series = series.astype(object).copy()
        series.iloc[draw(st.integers(0, len(series) - 1))] = draw(cells)
    elif kind == "column":
        series = pd.Series([draw(cells)] * len(series), index=series.index, dtype=object)
    elif kind == "scale":
        series = pd.to_numeric(series, errors="coerce") * draw(st.sampled_from([1e-3, 1e3, -1.0, 57.3]))
    else:
        try:
            series = series.astype(draw(st.sampled_from(["object", "string", "float32"])))
        except (ValueError, TypeError):  # text as float32: that column stays as it was
            pass
    return series


@st.composite
def log_frames(draw):
    """The valid log with rows, cells and whole columns broken: types, NaN, order, units, names (also
    duplicated), rows cut or reversed."""
    columns = [(name, LOG[name]) for name in LOG.columns]
    rows = slice(None)
    for _ in range(draw(st.integers(1, 4))):
        if not columns:
            break
        j = draw(st.integers(0, len(columns) - 1))
        kind = draw(st.sampled_from(["value", "value", "drop", "rows", "rename"]))
        name, series = columns[j]
        if kind == "value":
            columns[j] = (name, _broken_column(draw, series))
        elif kind == "drop":
            del columns[j]
        elif kind == "rows":
            k = draw(st.integers(0, len(LOG)))
            rows = draw(st.sampled_from([slice(0, k), slice(k, None), slice(None, None, -1)]))
        else:
            columns[j] = (draw(st.sampled_from(["time", "ax", "", "Time", name + " "])), series)
    frame = pd.concat([c for _, c in columns], axis=1) if columns else pd.DataFrame(index=LOG.index)
    frame.columns = [n for n, _ in columns]
    return frame.iloc[rows]


@FUZZ
@given(frame=log_frames(), edit=st.booleans(), data=st.data())
def test_telemetry_csv_loads_or_names_the_file(scratch, frame, edit, data):
    text = frame.to_csv(index=False)
    if edit:
        text = data.draw(text_edits(text))
    path = _write(scratch / "log.csv", text.encode("utf-8", "surrogatepass"))
    check(path, lambda: load_telemetry(path, TRACK))


@FUZZ
@given(frame=log_frames(), garbage=st.one_of(st.none(), st.binary(max_size=200)))
def test_telemetry_parquet_loads_or_names_the_file(scratch, frame, garbage):
    path = scratch / "log.parquet"
    if garbage is not None:
        path.write_bytes(b"PAR1" + garbage + b"PAR1")
    else:
        try:
            frame.to_parquet(path, index=False)
        except (ValueError, TypeError, OverflowError):  # pyarrow cannot store this mix: a broken file instead
            path.write_bytes(b"PAR1PAR1")
    check(path, lambda: load_telemetry(path, TRACK))


# --- camera files and sidecars ---------------------------------------------------------------------


@FUZZ
@given(doc=yaml_documents(CAMERA))
def test_camera_files_load_or_name_the_file(scratch, doc):
    path = _write(scratch / "camera.yaml", doc)
    check(path, lambda: read_camera_file(path))


@FUZZ
@given(doc=st.one_of(mutated(SIDECAR).map(lambda d: json.dumps(d, allow_nan=True).encode()),
                     text_edits(json.dumps(SIDECAR, indent=1)).map(lambda t: t.encode("utf-8", "surrogatepass")),
                     st.binary(max_size=300)))
def test_sidecars_load_or_name_the_file(scratch, doc):
    video = scratch / "clip.mp4"
    if not video.exists():
        shutil.copy(CLIP, video)
    path = _write(scratch / "clip.json", doc)

    def load():
        side = read_sidecar(video)
        offset = video_offset_for(video, None)
        assert math.isfinite(offset)
        camera_for_video(video)
        return side

    check(path, load)


# --- fixes files -----------------------------------------------------------------------------------

FIXES = pd.DataFrame({"time": [4.0, 8.2], "gate_id": ["G1", "G2"], "lap": [1, 1], "north": [0.0, 380.0],
                      "east": [0.7, 23.8], "cov_nn": [0.09, 0.04], "cov_ne": [0.0, 0.01], "cov_ee": [1.0, 1.0],
                      "frame_first": [20, 140], "frame_last": [35, 160], "confidence": [0.8, 0.9],
                      "lateral_offset": [0.7, -1.1], "sigma_time": [0.004, 0.002], "speed": [90.0, 89.0]})


@st.composite
def fix_frames(draw):
    columns = [(name, FIXES[name]) for name in FIXES.columns]
    for _ in range(draw(st.integers(1, 3))):
        j = draw(st.integers(0, len(columns) - 1)) if columns else None
        if j is None:
            break
        if draw(st.integers(0, 4)) == 0:
            del columns[j]
        else:
            columns[j] = (columns[j][0], _broken_column(draw, columns[j][1]))
    frame = pd.concat([c for _, c in columns], axis=1) if columns else pd.DataFrame(index=FIXES.index)
    frame.columns = [n for n, _ in columns]
    return frame


@FUZZ
@given(frame=fix_frames(), parquet=st.booleans(), data=st.data())
def test_fixes_files_load_or_name_the_file(scratch, frame, parquet, data):
    if parquet:
        path = scratch / "fixes.parquet"
        try:
            frame.to_parquet(path, index=False)
        except (ValueError, TypeError, OverflowError):
            path.write_bytes(b"PAR1\x00PAR1")
    else:
        path = _write(scratch / "fixes.csv", data.draw(text_edits(frame.to_csv(index=False))).encode(
            "utf-8", "surrogatepass"))
    check(path, lambda: read_fixes(path, TRACK, lambda t: 80.0))


# --- bearings files --------------------------------------------------------------------------------

_R = 1.0 / np.sqrt(2.0)
BEARINGS = pd.DataFrame({
    "time": [4.0, 4.0], "frame": [120, 120], "gate_id": ["G1", "G1"], "lap": [1, 1], "pylon": [0, 1],
    "base_x": [_R, _R], "base_y": [0.0, 0.0], "base_z": [_R, _R], "top_x": [1.0, 1.0], "top_y": [0.0, 0.0],
    "top_z": [0.0, 0.0], "north": [0.0, 0.0], "east": [-7.0, 7.0], "base_down": [0.0, 0.0],
    "top_north": [0.0, 0.0], "top_east": [-7.0, 7.0], "top_down": [-25.0, -25.0],
    "lever_x": [-0.4, -0.4], "lever_y": [0.0, 0.0], "lever_z": [-0.5, -0.5],
    "sigma_cross_base": [2e-3, 2e-3], "sigma_cross_top": [2e-3, 2e-3], "sigma_along_base": [3e-3, 3e-3],
    "sigma_along_top": [3e-3, 3e-3], "rho_cross": [0.0, 0.0], "dt_base": [0.0, 0.0], "dt_top": [0.0, 0.0],
    "confidence": [0.9, 0.9]})  # fmt: skip


@st.composite
def bearing_frames(draw):
    columns = [(name, BEARINGS[name]) for name in BEARINGS.columns]
    for _ in range(draw(st.integers(1, 3))):
        j = draw(st.integers(0, len(columns) - 1))
        if draw(st.integers(0, 4)) == 0:
            del columns[j]
        else:
            columns[j] = (columns[j][0], _broken_column(draw, columns[j][1]))
        if not columns:
            break
    frame = pd.concat([c for _, c in columns], axis=1) if columns else pd.DataFrame(index=BEARINGS.index)
    frame.columns = [n for n, _ in columns]
    return frame


@FUZZ
@given(frame=bearing_frames(), data=st.data())
def test_bearings_files_load_or_name_the_file(scratch, frame, data):
    path = _write(scratch / "bearings.csv", data.draw(text_edits(frame.to_csv(index=False))).encode(
        "utf-8", "surrogatepass"))
    check(path, lambda: read_bearings(path, TRACK))


def test_valid_files_of_every_reader_load(scratch):
    """The fuzzers start from files that load: a mutation is what breaks them."""
    (scratch / "g.yaml").write_text(yaml.safe_dump(GATES))
    load_track(scratch / "g.yaml")
    LOG.to_csv(scratch / "ok.csv", index=False)
    LOG.to_parquet(scratch / "ok.parquet", index=False)
    assert len(load_telemetry(scratch / "ok.csv", TRACK).imu) == len(LOG)
    assert len(load_telemetry(scratch / "ok.parquet", TRACK).gps) == 15
    (scratch / "c.yaml").write_text(yaml.safe_dump(CAMERA))
    read_camera_file(scratch / "c.yaml")
    FIXES.to_csv(scratch / "f.csv", index=False)
    assert len(read_fixes(scratch / "f.csv", TRACK, lambda t: 80.0)) == 2
    BEARINGS.to_csv(scratch / "b.csv", index=False)
    assert len(read_bearings(scratch / "b.csv", TRACK)) == 2
