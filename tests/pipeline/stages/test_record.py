"""The Rerun recorder writes every entity of the design's tree, with as many rows as were logged, and a
default blueprint that tells the run a stage at a time (pipeline.stages.record_views)."""

from __future__ import annotations

import re

import numpy as np
import pytest
import rerun.blueprint as rrb

from pipeline.stages import record_views
from pipeline.stages.record import Recorder, rrd_rows
from pipeline.stages.results import VARIANTS, VideoInfo
from tests.support import synthetic


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rec")
    rng = np.random.default_rng(1)
    trk = synthetic.track()
    t, ned, passages = synthetic.truth_path(trk)
    tel = synthetic.telemetry(t, ned, rng)
    estimates = synthetic.fake_estimates(t, ned)
    estimates["filter3_g"].rejected_time["gps"] = t[[40, 90, 91]]  # three samples the gate rejected
    estimates["filter3_g"].rejected["gps"] = 3
    estimates["smoother4_g"].innovations["gps"].nu[5] = 2000.0  # one spike [m] among ~N(0, 2 m) innovations
    clip = tmp / "clip.mp4"
    pts = synthetic.write_clip(clip)
    path = tmp / "racepath.rrd"
    rec = Recorder(path, run_id="test", origin=trk.origin)
    rec.log_track(trk)
    rec.log_telemetry(tel)
    flagged = (tel.gps.time > 10) & (tel.gps.time < 20)
    rec.log_gps(tel.gps, np.interp(tel.gps.time, tel.baro.time, -tel.baro.values[:, 0]), flagged)
    labels = [f"{g} lap {lap}" for lap, g in zip(passages.lap, passages.gate_id, strict=True)]
    rec.log_fixes(passages.time, passages.ned, labels)
    rec.log_truth(t, ned, passages.time, passages.ned, list(passages.gate_id))
    for est in estimates.values():
        rec.log_estimate(est, t, ned)
    video = VideoInfo(str(clip), video_offset=0.37, frame_pts=pts)
    rec.log_video(video)
    rec.log_detections(synthetic.detections(len(pts)), pts - 0.37)
    rec.log_guide(synthetic.detections(len(pts)), synthetic.detections(len(pts)), pts - 0.37)
    rec.log_passages(passages.time[:3], ["a", "b", "c"])
    rec.close()
    return path, rec, len(t), len(tel.gps.time), int(flagged.sum()), len(pts)


def test_rrd_holds_every_design_entity(recording):
    path, rec, *_ = recording
    rows = {k.lstrip("/"): v for k, v in rrd_rows(path).items()}
    for entity in ("video", "video/detections", "video/regions", "video/rejected", "video/passages",
                   "world/gates/pylons", "world/gates/lines",
                   "world/gps/reliable", "world/gps/flagged", "world/fixes", "world/truth/path",
                   "world/filter3_g/path", "world/filter3_g/ellipse", "world/smoother1/position",
                   "telemetry/imu/acc", "telemetry/baro", "estimation/filter3/model_prob",
                   "estimation/filter2/s_k", "estimation/filter1/innovation/gps", "map/gates", "map/truth",
                   "map/smoother3_g", "map/gps", "estimation/filter3_g/rejected/gps"):
        assert entity in rows, entity


def test_rrd_row_counts_equal_what_was_logged(recording):
    path, rec, n_t, n_gps, n_flagged, n_frames = recording
    rows = {k.lstrip("/"): v for k, v in rrd_rows(path).items() if not k.startswith("/__")}
    logged = dict(rec.rows)
    assert {k: rows.get(k, 0) for k in logged} == logged
    # and the logged counts are the sizes of the inputs (style rows are the +1 static row)
    assert logged["world/truth/position"] == n_t + 1
    assert logged["world/filter1/position"] == n_t + 1
    assert logged["world/gps/flagged"] == n_flagged + 1
    assert logged["world/gps/reliable"] == n_gps - n_flagged + 1
    assert logged["video"] == n_frames + 1  # the asset + one frame reference per frame
    assert logged["video/detections"] == n_frames  # one partition per frame, empty ones clear the boxes
    assert logged["video/regions"] == logged["video/rejected"] == n_frames  # guided detection, the same way
    assert logged["estimation/filter3_g/rejected/gps"] == 3 + 1  # one row per rejected sample + the style


def test_unfinished_recording_leaves_no_file(tmp_path):
    path = tmp_path / "racepath.rrd"
    with pytest.raises(RuntimeError):
        with Recorder(path, run_id="x") as rec:
            rec.log_truth(np.arange(3.0), np.zeros((3, 3)))
            raise RuntimeError("stage failed")
    assert list(tmp_path.iterdir()) == []


# ---- the default blueprint ------------------------------------------------------------------------------------


def _walk(node):
    """Every view under a blueprint container, depth first."""
    if isinstance(node, rrb.View):
        yield node
    else:
        for child in node.contents:
            yield from _walk(child)


def _tabs(rec):
    root = rec.blueprint().root_container
    assert isinstance(root, rrb.Tabs)
    return {tab.name: list(_walk(tab)) for tab in root.contents}


def _values(batch):
    return batch.as_arrow_array().to_pylist()


def _hidden(view):
    return {path.lstrip("/") for path, b in view.visualizer_overrides.items()
            if isinstance(b, rrb.EntityBehavior) and _values(b.visible) == [False]}


def _visible(view):
    return [c.removeprefix("+ /") for c in view.contents if c.removeprefix("+ /") not in _hidden(view)]


def test_the_blueprint_tells_the_run_a_stage_at_a_time(recording):
    """Video and passages first, then the estimate in 3-D and on the map, then its uncertainty."""
    _, rec, *_ = recording
    tabs = _tabs(rec)
    assert list(tabs) == ["1 video", "2 estimate", "3 uncertainty", "4 sensors"]
    kinds = {name: {(type(v).__name__, v.origin) for v in views} for name, views in tabs.items()}
    assert {("Spatial2DView", "/video"), ("TextLogView", "/video/passages")} <= kinds["1 video"]
    assert {("Spatial3DView", "/world"), ("MapView", "/map")} <= kinds["2 estimate"]
    titles = {v.name for v in tabs["3 uncertainty"]}
    assert {"IMM model probability [-]", "0.99 horizontal ellipse, semi-major axis [m]"} <= titles


def test_every_plot_shows_one_quantity_in_one_unit_and_every_series_is_in_one_plot(recording):
    _, rec, *_ = recording
    plots = [v for views in _tabs(rec).values() for v in views if isinstance(v, rrb.TimeSeriesView)]
    seen = []
    for view in plots:
        assert len(re.findall(r"\[[^\]]+\]", view.name)) == 1, view.name  # one unit in the title
        entities = [c.removeprefix("+ /") for c in view.contents]
        assert all(c.startswith("+ /") for c in view.contents), view.contents  # explicit entities, no subtree
        quantity = {re.sub(r"^estimation/[^/]+/", "", e) for e in entities}
        same_stream = {q.split("/")[0] for q in quantity}
        assert len(quantity) == 1 or same_stream == {"rejected"}, (view.name, quantity)
        seen += entities
    scalars = {e for e in rec.rows if e.startswith(("estimation/", "telemetry/"))}
    assert sorted(seen) == sorted(scalars)  # each series in exactly one plot


def test_truth_and_the_best_variant_are_shown_the_others_are_one_click_away(recording):
    _, rec, *_ = recording
    tabs = _tabs(rec)
    world = next(v for v in tabs["2 estimate"] if isinstance(v, rrb.Spatial3DView))
    geo = next(v for v in tabs["2 estimate"] if isinstance(v, rrb.MapView))
    keys = rec.story.variants  # the best: Smoother 4 + G (pipeline.stages.flight_path.PREFERENCE)
    assert len(keys) == len(VARIANTS) and "smoother4_g" in keys
    assert _hidden(world) == {f"world/{k}" for k in keys if k != "smoother4_g"}  # truth, GPS, fixes shown
    assert _hidden(geo) == {f"map/{k}" for k in keys if k != "smoother4_g"}
    by_title = {v.name: v for views in tabs.values() for v in views if isinstance(v, rrb.TimeSeriesView)}
    assert _visible(by_title["horizontal error vs truth [m]"]) == ["estimation/smoother4_g/error"]
    assert len(by_title["horizontal error vs truth [m]"].contents) == len(VARIANTS)
    # the best variant that has the quantity: Smoother 4 has no IMM, Smoother 3 + G's model probability
    assert _visible(by_title["IMM model probability [-]"]) == ["estimation/smoother3_g/model_prob"]
    # the AUKF-CS scale of Smoother 2 + G
    assert _visible(by_title["AUKF-CS covariance scale s_k [-]"]) == ["estimation/smoother2_g/s_k"]
    rejected = by_title["samples rejected by the innovation gate [count]"]
    assert _visible(rejected) == ["estimation/filter3_g/rejected/gps"]


def test_a_plot_y_range_is_not_stretched_by_a_spike(recording):
    """Smoother 4 + G's GPS innovations are N(0, 2 m) with one 2000 m spike: the range covers the 2 m
    scatter (99.5 % within +-5.2 m), not the spike; probabilities keep [0, 1]."""
    _, rec, *_ = recording
    views = {v.name: v for vs in _tabs(rec).values() for v in vs}
    lo, hi = _values(views["GPS innovation [m]"].properties["ScalarAxis"].range)[0]
    assert -10.0 < lo < -3.0 and 3.0 < hi < 10.0
    lo, hi = _values(views["IMM model probability [-]"].properties["ScalarAxis"].range)[0]
    assert lo <= 0.0 and hi >= 1.0


def test_the_3d_view_and_the_map_are_framed_to_the_course(recording):
    """Every pylon and the whole flown path (truth and best variant: the turns run past the gates) in a pinhole
    of the viewer's field of view at the blueprint's eye, spanning at least half the view's width; on the map,
    the same within the map view and at least half its height or width."""
    _, rec, *_ = recording
    tabs = _tabs(rec)
    world = next(v for v in tabs["2 estimate"] if isinstance(v, rrb.Spatial3DView))
    eye = world.properties["EyeControls3D"]
    pos, target = np.array(_values(eye.position)[0]), np.array(_values(eye.look_target)[0])
    up = -np.array(_values(eye.eye_up)[0])  # NED: the eye's up is -down
    course = rec.story.frame()
    assert len(course) > len(rec.story.course)  # the paths are in it
    fwd = (target - pos) / np.linalg.norm(target - pos)
    right = np.cross(fwd, -up)
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, fwd)
    rel = course - pos
    depth = rel @ fwd
    assert np.all(depth > 0)
    tan_y = np.tan(0.5 * record_views.FOV_Y)
    x = (rel @ right) / depth / (tan_y * record_views.VIEW_ASPECT)  # -1..1 across the view
    y = (rel @ cam_up) / depth / tan_y
    assert np.all(np.abs(x) <= 1.0) and np.all(np.abs(y) <= 1.0)
    assert np.ptp(x) >= 1.0  # at least half the width
    geo = next(v for v in tabs["2 estimate"] if isinstance(v, rrb.MapView))
    zoom = _values(geo.properties["MapZoom"].zoom)[0]
    mpp = record_views.EARTH_MPP * np.cos(np.radians(rec.story.origin_lat)) / 2.0**zoom
    px_north, px_east = np.ptp(course[:, 0]) / mpp, np.ptp(course[:, 1]) / mpp
    w, h = record_views.MAP_PX
    assert px_north <= h and px_east <= w
    assert px_north >= 0.5 * h or px_east >= 0.5 * w


def test_the_passages_log_gives_its_text_the_width(recording):
    _, rec, *_ = recording
    log = next(v for v in _tabs(rec)["1 video"] if isinstance(v, rrb.TextLogView))
    columns = {c["kind"]: c["visible"] for c in _values(log.properties["TextLogColumns"].text_log_columns)}
    assert columns == {3: True, 1: False, 2: False}  # body shown; entity path and level hidden
    timelines = _values(log.properties["TextLogColumns"].timeline_columns)
    assert all(not c["visible"] for c in timelines)  # the text has the time; the narrow time column is hidden


def test_every_plot_spans_the_whole_recording(recording):
    """The viewer's default x range follows the cursor with a window of its own: the plots open on the race."""
    _, rec, n_t, *_ = recording
    lo, hi = rec.story.t_span
    for views in _tabs(rec).values():
        for v in views:
            if isinstance(v, rrb.TimeSeriesView):
                rng = v.properties["TimeAxis"].view_range.as_arrow_array().to_pylist()[0]
                assert rng["start"] == pytest.approx(lo * 1e9) and rng["end"] == pytest.approx(hi * 1e9)  # [ns]
