"""The recording's default blueprint: the run told a stage at a time (docs/recording.md).

Tabs, in the order a user meets the run:

1. **video**: the cockpit video with the detected pylons' boxes, and the passages log;
2. **estimate**: the 3-D world and the map framed to the course, the best variant against the
   GPS points, the camera fixes and (simulated races) the truth; below, the horizontal error
   against the truth and the GPS and camera innovations;
3. **uncertainty**: the 0.99 horizontal ellipse's semi-major axis, the IMM's model probability,
   the AUKF-CS scale factor and the samples the innovation gate rejected;
4. **sensors**: the raw telemetry and its innovations, one sensor and one unit per plot;
5. **pilot's sheet** (when there is one).

One quantity (and unit) per plot.  Every variant's entities are in each view, but only the best
variant with that quantity (:data:`pipeline.stages.flight_path.PREFERENCE`) and the truth are
visible: the others are one click away (the eye icon in the blueprint panel, ``EntityBehavior
(visible=False)`` here).  A plot's y range is its visible series' 0.5 %-99.5 % quantiles, padded by
10 % of their span below and, above, by 10 % plus 10 % per legend entry (the legend sits in the top left
corner and would cover the top of the data): a few spikes (< 0.5 % of the samples, e.g. a 2 km GPS
outlier) no longer squash the rest into a line; zoom and pan stay free.  Its x range is the whole
recording (the viewer's default follows the time cursor with a window of its own).

This module only builds the blueprint; :class:`pipeline.stages.record.Recorder` collects the plots
while it logs and sends it when it closes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import rerun.blueprint as rrb
from rerun.blueprint.encodings import TextLogColumn, TimelineColumn

from pipeline.stages.flight_path import PREFERENCE

QUANTILES = (0.005, 0.995)  # y range of a plot: spikes of fewer than 0.5 % of its samples stay off-scale
PAD = 0.1  # and 10 % of that span on both sides
LEGEND_ROW = 0.1  # headroom above the data per legend entry (fraction of the span), at most LEGEND_MAX
LEGEND_MAX = 0.6
# The viewer's layout in a 1280 x 720 browser window with the blueprint panel open and the time panel
# collapsed (measured on the screenshots of docs/recording.md): in the "estimate" tab the 3-D view is
# ~430 x 600 px and the map ~325 x 600 px.
MAP_PX = (325.0, 600.0)  # (width, height) [px]
MAP_MARGIN = 1.25  # the flown course fills at most 80 % of the map
EARTH_MPP = 156543.03392  # [m / px] web-Mercator ground resolution at zoom 0 on the equator (256 px tiles)
FOV_Y = np.radians(55.0)  # Rerun's default vertical field of view of the 3-D view's camera
VIEW_ASPECT = 430.0 / 600.0  # the 3-D view's width / height in that layout
ELEVATION = np.radians(35.0)  # the 3-D eye looks down on the course from 35 deg above the horizon


@dataclass
class Plot:
    """One time-series plot: one quantity, every variant's entity of it, the best ones shown."""

    key: str  # identifies the quantity, e.g. "innovation/gps"
    title: str  # quantity and unit, e.g. "GPS innovation [m]"
    tab: str  # "estimate", "uncertainty" or "sensors"
    entities: dict[str, str | None] = field(default_factory=dict)  # entity path -> variant key (None: no variant)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)  # entity -> (low, high) quantiles
    series: dict[str, int] = field(default_factory=dict)  # entity -> its number of series (legend entries)
    fixed_range: tuple[float, float] | None = None  # a quantity with known bounds (probability)

    def add(self, entity: str, variant: str | None, values: np.ndarray) -> None:
        self.entities[entity] = variant
        v = np.asarray(values, float)
        self.series[entity] = 1 if v.ndim < 2 else v.shape[1]
        v = v[np.isfinite(v)]
        if v.size:
            lo, hi = np.quantile(v, QUANTILES)
            self.ranges[entity] = (float(lo), float(hi))

    def shown(self) -> list[str]:
        """The entities visible by default: those of no variant, and the best variant's."""
        variants = {v for v in self.entities.values() if v is not None}
        best = next((k for k in PREFERENCE if k in variants), min(variants) if variants else None)
        return [e for e, v in self.entities.items() if v is None or v == best]

    def y_range(self) -> tuple[float, float] | None:
        shown = self.shown()
        spans = [self.fixed_range] if self.fixed_range is not None else [self.ranges[e] for e in shown
                                                                          if e in self.ranges]
        if not spans:
            return None
        lo, hi = min(s[0] for s in spans), max(s[1] for s in spans)
        span = hi - lo if hi > lo else max(abs(hi), 1.0)
        legend = min(LEGEND_ROW * sum(self.series.get(e, 1) for e in shown), LEGEND_MAX)
        return lo - PAD * span, hi + (PAD + legend) * span


@dataclass
class Story:
    """What the recording holds, as the blueprint needs it."""

    variants: list[str] = field(default_factory=list)  # variant keys logged, in logging order
    plots: dict[str, Plot] = field(default_factory=dict)
    course: np.ndarray | None = None  # (n, 3) NED of the pylon bases and tops [m]
    paths: dict[str, np.ndarray] = field(default_factory=dict)  # "truth" / variant key -> (n, 3) NED, decimated
    t_span: tuple[float, float] | None = None  # [s] first and last time of the recording's time series
    origin_lat: float | None = None  # [deg] for the map zoom
    video: bool = False
    passages: bool = False
    documents: list[str] = field(default_factory=list)

    def plot(self, key: str, title: str, tab: str, fixed_range=None) -> Plot:
        if key not in self.plots:
            self.plots[key] = Plot(key, title, tab, fixed_range=fixed_range)
        return self.plots[key]

    def best(self) -> str | None:
        return next((k for k in PREFERENCE if k in self.variants), self.variants[0] if self.variants else None)

    def add_time(self, t: np.ndarray) -> None:
        if len(t):
            lo, hi = float(np.min(t)), float(np.max(t))
            self.t_span = (lo, hi) if self.t_span is None else (min(lo, self.t_span[0]), max(hi, self.t_span[1]))

    def frame(self) -> np.ndarray | None:
        """The points a view must hold: the pylons, the truth and the best variant's path (a path runs
        past the gates in its turns)."""
        parts = [self.course] + [self.paths.get(k) for k in ("truth", self.best())]
        parts = [p for p in parts if p is not None and len(p)]
        return np.vstack(parts) if parts else None


def _hidden(paths) -> dict[str, rrb.EntityBehavior]:
    return {p: rrb.EntityBehavior(visible=False) for p in paths}


def _time_series(plot: Plot, t_span) -> rrb.TimeSeriesView:
    shown = set(plot.shown())
    y = plot.y_range()
    x = None
    if t_span is not None:
        x = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=t_span[0]),
                                                  end=rrb.TimeRangeBoundary.absolute(seconds=t_span[1])))
    return rrb.TimeSeriesView(
        origin="/",
        contents=[f"+ /{e}" for e in plot.entities],
        name=plot.title,
        overrides=_hidden(e for e in plot.entities if e not in shown),
        axis_x=x,
        axis_y=rrb.ScalarAxis(range=y, zoom_lock=False) if y is not None else None,
        plot_legend=rrb.PlotLegend(corner="LeftTop", visible=True),
    )


def _in_view(points: np.ndarray, eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Normalised view coordinates (n, 2), -1..1 across the width and the height, of NED points seen by a
    pinhole at ``eye`` looking at ``target`` with the up vector -down (FOV_Y, VIEW_ASPECT)."""
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0.0, 0.0, 1.0])  # fwd x down: to the right of the screen
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    rel = points - eye
    depth = np.maximum(rel @ fwd, 1e-6)
    tan_y = np.tan(0.5 * FOV_Y)
    return np.column_stack([(rel @ right) / depth / (tan_y * VIEW_ASPECT), (rel @ up) / depth / tan_y])


def eye_for(course: np.ndarray) -> rrb.EyeControls3D:
    """An orbital eye on the course's centre, elevated ``ELEVATION``, at the nearest distance where every
    point is inside 90 % of the view (pinhole projection, :func:`_in_view`; perspective spreads the near
    side, so the distance is found by projecting).  Of the four horizontal directions along and across
    the course's long axis, the one that frames it from nearest (the largest picture) wins: broadside in
    a wide view, end-on in a tall one."""
    ne = course[:, :2]
    centre = np.r_[0.5 * (ne.min(axis=0) + ne.max(axis=0)), 0.5 * (course[:, 2].min() + course[:, 2].max())]
    rel = ne - centre[:2]
    _, _, vt = np.linalg.svd(rel - rel.mean(axis=0), full_matrices=False)
    long_axis = vt[0] if len(rel) > 1 else np.array([1.0, 0.0])
    side = np.array([-long_axis[1], long_axis[0]])
    size = max(float(np.ptp(rel, axis=0).max()), 50.0)
    best = None
    for horizontal in (-side, side, -long_axis, long_axis):
        direction = np.r_[np.cos(ELEVATION) * horizontal, -np.sin(ELEVATION)]  # NED: up is -down
        distance = 0.1 * size
        for _ in range(120):  # 1.05^120 = 350 x: far more than any course needs
            if np.abs(_in_view(course, centre + direction * distance, centre)).max() <= 0.9:
                break
            distance *= 1.05
        if best is None or distance < best[0] - 1e-9:
            best = (distance, direction)
    distance, direction = best
    return rrb.EyeControls3D(kind="Orbital", position=centre + direction * distance, look_target=centre,
                             eye_up=(0.0, 0.0, -1.0))


def map_zoom(course: np.ndarray, lat_deg: float) -> float:
    """The web-Mercator zoom at which the course's north and east extents fit ``MAP_PX`` with ``MAP_MARGIN``:
    ground resolution EARTH_MPP cos(lat) / 2^zoom [m / px]."""
    extent = np.ptp(course[:, :2], axis=0)  # [north, east] m
    mpp = MAP_MARGIN * max(extent[0] / MAP_PX[1], extent[1] / MAP_PX[0], 0.5)
    return float(np.clip(np.log2(EARTH_MPP * np.cos(np.radians(lat_deg)) / mpp), 1.0, 19.0))


def story_blueprint(story: Story) -> rrb.Blueprint:
    """The default blueprint of a recording (module docstring)."""
    best = story.best()
    others = [k for k in story.variants if k != best]
    tabs = []
    if story.video or story.passages:
        stage1 = []
        if story.video:
            stage1.append(rrb.Spatial2DView(origin="/video", name="cockpit video: detected pylons"))
        if story.passages:  # the text carries the time: the time column (too narrow for it) is hidden
            stage1.append(rrb.TextLogView(
                origin="/video/passages", name="passages",
                columns=rrb.TextLogColumns(timeline_columns=[TimelineColumn("time", visible=False),
                                                             TimelineColumn("frame", visible=False)],
                                           text_log_columns=[TextLogColumn("Body", visible=True),
                                                             TextLogColumn("EntityPath", visible=False),
                                                             TextLogColumn("LogLevel", visible=False)])))
        tabs.append(rrb.Horizontal(*stage1, column_shares=[3, 1][: len(stage1)], name="1 video"))

    frame = story.frame()
    world = rrb.Spatial3DView(
        origin="/world", name="world (NED)",
        overrides=_hidden(f"/world/{k}" for k in others),
        eye_controls=eye_for(frame) if frame is not None else None,
    )
    geo = rrb.MapView(
        origin="/map", name="map",
        overrides=_hidden(f"/map/{k}" for k in others),
        zoom=map_zoom(frame, story.origin_lat) if frame is not None and story.origin_lat is not None else None,
    )
    stage2 = [world, geo]
    plots = [_time_series(p, story.t_span) for p in story.plots.values() if p.tab == "estimate"]
    if plots:
        stage2.append(rrb.Vertical(*plots))
    tabs.append(rrb.Horizontal(*stage2, column_shares=[4, 3, 3][: len(stage2)], name="2 estimate"))

    uncertainty = [_time_series(p, story.t_span) for p in story.plots.values() if p.tab == "uncertainty"]
    if uncertainty:
        tabs.append(rrb.Grid(*uncertainty, grid_columns=2, name="3 uncertainty"))
    sensors = [_time_series(p, story.t_span) for p in story.plots.values() if p.tab == "sensors"]
    if sensors:
        tabs.append(rrb.Grid(*sensors, grid_columns=3, name="4 sensors"))
    for doc in story.documents:
        tabs.append(rrb.TextDocumentView(origin=f"/{doc}", name="pilot's sheet"))
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=0),
        rrb.BlueprintPanel(state="expanded"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="time", state="collapsed"),
    )
