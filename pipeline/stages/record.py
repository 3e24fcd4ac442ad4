"""Record every stage of a run to one Rerun .rrd (entity tree: docs/architecture.md "Rerun entities").

The recorder receives results (arrays and the dataclasses of :mod:`pipeline.stages.results`)
and logs them; no numerical code calls it.  Timelines: ``time`` (telemetry
seconds, a duration) and ``frame`` (video frame index).  Bulk series go through
one ``send_columns`` call each.  The file is written to a temporary name beside
the target and renamed when :meth:`Recorder.close` has written the footer, so a
crash never leaves a half-written ``racepath.rrd``.

Entities::

    video                       AssetVideo + VideoFrameReference per frame
    video/detections            Boxes2D, one partition per frame
    video/regions               Boxes2D: guided detection's predicted pylon regions (gate, pylon, range)
    video/rejected              Boxes2D: candidates guided detection rejected, labelled with the reason
    video/passages              TextLog of the passages found in the video
    world/gates/pylons, /lines  LineStrips3D
    world/gps/reliable, /flagged  Points3D per GPS sample (flag: IMM P(model 2) > 0.5)
    world/fixes                 Points3D of the camera fixes
    world/bearings              LineStrips3D: the pylon bearing rays of the frame at the cursor
    world/truth/path, /position, /passages   (simulated races)
    world/<variant>/path        LineStrips3D of the whole path
    world/<variant>/position    Points3D per estimate sample
    world/<variant>/ellipse     Ellipsoids3D: flat 0.99 horizontal ellipse (decimated)
    telemetry/imu/acc, /gyro, telemetry/ahrs, /baro, /tas   Scalars
    estimation/<variant>/innovation/<stream>, /s_k, /model_prob, /error, /ellipse_major   Scalars
    map/gates, map/gps, map/truth, map/<variant>   GeoPoints / GeoLineStrings

:attr:`Recorder.rows` counts the rows sent per entity, so a test can compare the
file read back with what was logged.  :attr:`Recorder.story` collects what the default blueprint
needs (:mod:`pipeline.stages.record_views`), which :meth:`Recorder.close` sends.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import rerun as rr

from pipeline.io.atomic import UMASK
from pipeline.io.telemetry import Series
from pipeline.stages.ellipses import horizontal_ellipses
from pipeline.stages.record_views import Story, story_blueprint
from pipeline.stages.results import Detections, Estimate, VideoInfo

COLOURS = {"blue": (40, 90, 230), "red": (220, 40, 40), "yellow": (240, 200, 30), "green": (40, 180, 60)}
GPS_OK = (60, 180, 75)
GPS_FLAGGED = (230, 25, 75)
TRUTH = (20, 20, 20)
FIX = (255, 140, 0)
VARIANT_COLOURS = {  # filter family -> base colour; "+ G" brighter, smoother darker
    "ukf": np.array([31, 119, 180]),
    "aukf": np.array([44, 160, 44]),
    "imm": np.array([148, 103, 189]),
    "graph": np.array([214, 39, 40]),
}
ELLIPSE_RATE_HZ = 5.0  # ellipses in the 3-D view: enough to follow, small enough to keep the file light
MAP_POINTS = 2000  # map tracks decimated to at most this many vertices
# per innovation stream: (plot title with unit, names of its components, tab of the story)
INNOVATIONS = {
    "gps": ("GPS innovation [m]", ["north", "east"], "estimate"),
    "camera": ("camera fix innovation [m]", ["north", "east"], "estimate"),
    "ahrs": ("AHRS innovation [quaternion, -]", ["e0", "e1", "e2", "e3"], "sensors"),
    "baro": ("baro innovation [m]", ["altitude"], "sensors"),
    "tas": ("TAS innovation [m/s]", ["tas"], "sensors"),
}
TELEMETRY = {  # entity -> (plot title with unit, column slice of the series, names)
    "telemetry/imu/acc": ("IMU specific force [m/s²]", slice(0, 3), ["A_x", "A_y", "A_z"]),
    "telemetry/imu/gyro": ("IMU angular rate [rad/s]", slice(3, 6), ["p", "q", "r"]),
    "telemetry/ahrs": ("AHRS attitude [rad]", slice(0, 3), ["roll", "pitch", "yaw"]),
    "telemetry/baro": ("baro altitude [m]", slice(0, 1), ["baro_alt"]),
    "telemetry/tas": ("true airspeed [m/s]", slice(0, 1), ["tas"]),
}
BEARING = (255, 200, 40)  # pylon bearing rays
REGION_COLOUR = (80, 220, 120)  # guided detection: predicted pylon regions
REJECTED_COLOUR = (255, 60, 60)  # guided detection: rejected candidates


def variant_colour(estimate: Estimate) -> tuple[int, int, int]:
    base = VARIANT_COLOURS[estimate.variant.filter].astype(float)
    if estimate.variant.camera:
        base = base + 0.45 * (255.0 - base)
    if estimate.variant.smoothed:
        base = base * 0.7
    return tuple(int(c) for c in np.clip(base, 0, 255))


def _decimate(n: int, max_points: int) -> np.ndarray:
    step = max(1, int(np.ceil(n / max_points)))
    idx = np.arange(0, n, step)
    if n and idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def _time(t) -> rr.TimeColumn:
    return rr.TimeColumn("time", duration=np.asarray(t, dtype=float))


WIND_PLOT = ("wind", "wind, NED velocity of the air: north and east [m/s]", "estimate")

class Recorder:
    """One recording stream with a file sink; ``close()`` completes and publishes the file."""

    def __init__(self, path: str | Path, run_id: str, origin=None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        self.origin = origin  # pipeline.gates.Origin for the map view (None: no map entities)
        self.rows: Counter[str] = Counter()
        self.story = Story(origin_lat=None if origin is None else float(origin.lat))
        self.rec = rr.RecordingStream("racepath", recording_id=run_id)
        self.rec.save(self._tmp)  # the blueprint is sent by close(), when the story is known
        self._log_static("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN)  # NED: x north, y east, z down
        self._closed = False

    # ---- plumbing -------------------------------------------------------------------------------------------

    def _log_static(self, entity: str, *archetypes) -> None:
        self.rec.log(entity, *archetypes, static=True)
        self.rows[entity] += 1

    def _send(self, entity: str, indexes, columns, rows: int) -> None:
        if rows == 0:
            return
        self.rec.send_columns(entity, indexes=indexes, columns=columns)
        self.rows[entity] += rows

    def _scalars(self, entity: str, t: np.ndarray, values: np.ndarray, names, colors=None, plot=None,
                 variant: str | None = None) -> None:
        """One scalar series per column; ``plot``: (key, title, tab[, fixed range]) of its blueprint plot."""
        values = np.asarray(values, dtype=float).reshape(len(t), -1)
        keep = np.all(np.isfinite(values), axis=1)  # never log NaN samples
        if not keep.any():
            return
        if plot is not None:
            self.story.plot(*plot).add(entity, variant, values[keep])
        self.story.add_time(np.asarray(t)[keep])
        names = list(names)
        style = rr.SeriesLines(names=names, colors=colors) if colors is not None else rr.SeriesLines(names=names)
        self._log_static(entity, style)
        self._send(entity, [_time(np.asarray(t)[keep])], rr.Scalars.columns(scalars=values[keep]), int(keep.sum()))

    def _geo(self, ned: np.ndarray) -> np.ndarray:
        lla = self.origin.to_geodetic(ned)
        return lla[..., :2]

    # ---- stages ---------------------------------------------------------------------------------------------

    def log_track(self, track) -> None:
        """Pylons (vertical strips from the base to the top) and gate lines, static; gates on the map."""
        strips, colours, labels, lines, line_labels, centres = [], [], [], [], [], []
        for gid in track.order:
            gate = track.gate(gid)
            for pylon in gate.pylons:
                top = pylon - np.array([0.0, 0.0, gate.height])
                strips.append(np.stack([pylon, top]))
                self.story.course = np.vstack([c for c in (self.story.course, strips[-1]) if c is not None])
                colours.append(COLOURS.get(gate.colour, (128, 128, 128)))
                labels.append(gid)
            lines.append(np.concatenate([gate.pylons[:, :2], np.zeros((2, 1))], axis=1))
            line_labels.append(gid)
            centres.append(gate.centre)
        self._log_static(
            "world/gates/pylons", rr.LineStrips3D(strips, colors=colours, radii=rr.Radius.ui_points(3.0), labels=labels,
                                                  show_labels=False)
        )
        self._log_static("world/gates/lines", rr.LineStrips3D(lines, colors=(200, 200, 200),
                                                               radii=rr.Radius.ui_points(1.0),
                                                               labels=line_labels, show_labels=True))
        if self.origin is not None:
            geo = self._geo(np.array(centres))
            self._log_static("map/gates", rr.GeoPoints(lat_lon=geo, radii=rr.Radius.ui_points(6.0), colors=FIX))

    def log_telemetry(self, telemetry) -> None:
        """Raw sensors as time series (``telemetry`` has Series-like ``imu ahrs baro tas`` with time/values)."""
        for entity, (title, cols, labels) in TELEMETRY.items():
            s = getattr(telemetry, entity.split("/")[1], None)
            if s is not None and len(s.time):
                self._scalars(entity, s.time, s.values[:, cols], labels, plot=(entity, title, "sensors"))

    def log_gps(self, gps: Series, down: np.ndarray, flagged: np.ndarray | None = None) -> None:
        """GPS north/east drawn at ``down`` (e.g. -baro), split by the unreliable flag (IMM P(model 2) > 0.5)."""
        ne = gps.values[:, :2]
        ok = np.all(np.isfinite(ne), axis=1) & np.isfinite(down)
        flagged = np.zeros(len(gps), bool) if flagged is None else np.asarray(flagged, bool)
        pos = np.concatenate([ne, np.asarray(down)[:, None]], axis=1)
        for name, sel, colour in (("reliable", ok & ~flagged, GPS_OK), ("flagged", ok & flagged, GPS_FLAGGED)):
            n = int(sel.sum())
            self._log_static(f"world/gps/{name}",
                             rr.Points3D.from_fields(colors=colour, radii=rr.Radius.ui_points(3.0)))
            self._send(f"world/gps/{name}", [_time(gps.time[sel])], rr.Points3D.columns(positions=pos[sel]), n)
        if self.origin is not None and ok.any():
            colours = np.where(flagged[ok, None], np.array(GPS_FLAGGED), np.array(GPS_OK)).astype(np.uint8)
            self._log_static("map/gps", rr.GeoPoints(lat_lon=self._geo(pos[ok]), colors=colours,
                                                     radii=rr.Radius.ui_points(2.5)))

    def log_fixes(self, time, ned, labels) -> None:
        """Camera gate fixes: the position assimilated at each detected passage."""
        time = np.asarray(time, dtype=float)
        if len(time) == 0:
            return
        self._log_static("world/fixes", rr.Points3D.from_fields(colors=FIX, radii=rr.Radius.ui_points(5.0),
                                                                show_labels=False))  # labels on hover
        self._send("world/fixes", [_time(time)],
                   rr.Points3D.columns(positions=np.asarray(ned, dtype=float), labels=list(labels)), len(time))

    def log_bearings(self, frame_times: np.ndarray, frame: np.ndarray, starts: np.ndarray, ends: np.ndarray,
                     labels) -> None:
        """Pylon bearing rays in the 3-D view (``world/bearings``), one partition per video frame (empty ones
        clear the last frame's rays): from the estimated camera centre along each measured ray to the
        pylon end it sees; ``frame`` (n,) sorted frame indices, ``starts``/``ends`` (n, 3) NED."""
        frame = np.asarray(frame, dtype=int)
        n_frames = len(frame_times)
        if not len(frame) or np.any(np.diff(frame) < 0) or frame.min() < 0 or frame.max() >= n_frames:
            return
        strips = np.stack([np.asarray(starts, float), np.asarray(ends, float)], axis=1)  # (n, 2, 3)
        self._log_static("world/bearings", rr.LineStrips3D.from_fields(colors=BEARING, radii=rr.Radius.ui_points(1.0),
                                                                       show_labels=False))
        self._send("world/bearings", [_time(frame_times), rr.TimeColumn("frame", sequence=np.arange(n_frames))],
                   rr.LineStrips3D.columns(strips=list(strips), labels=list(labels)).partition(
                       np.bincount(frame, minlength=n_frames)), n_frames)

    def log_truth(self, time, ned, passages_time=None, passages_ned=None, passages_labels=(), wind=None) -> None:
        time = np.asarray(time, dtype=float)
        ned = np.asarray(ned, dtype=float)
        if wind is not None:  # the simulator's wind, beside the estimated wind states
            self._scalars("estimation/truth/wind", time, wind, ["truth: wind north", "truth: wind east"],
                          colors=[TRUTH, (120, 120, 120)], plot=WIND_PLOT)
        idx = _decimate(len(time), 20000)
        self._log_static("world/truth/path", rr.LineStrips3D([ned[idx]], colors=TRUTH, radii=rr.Radius.ui_points(1.0)))
        self.story.paths["truth"] = ned[_decimate(len(ned), 500)]
        self._log_static("world/truth/position", rr.Points3D.from_fields(colors=TRUTH, radii=rr.Radius.ui_points(5.0)))
        self._send("world/truth/position", [_time(time)], rr.Points3D.columns(positions=ned), len(time))
        if passages_time is not None and len(passages_time):
            self._log_static("world/truth/passages", rr.Points3D(np.asarray(passages_ned, float), colors=TRUTH,
                                                                 radii=rr.Radius.ui_points(3.0),
                                                                 labels=list(passages_labels), show_labels=False))
        if self.origin is not None:
            self._log_static("map/truth", rr.GeoLineStrings(lat_lon=[self._geo(ned[_decimate(len(ned), MAP_POINTS)])],
                                                            colors=TRUTH, radii=rr.Radius.ui_points(1.5)))

    def log_estimate(self, est: Estimate, truth_time=None, truth_ned=None) -> None:
        """A variant's path, moving position, 0.99 ellipses and its own signals (innovations, s_k, P(model))."""
        key, colour = est.variant.key, variant_colour(est)
        self.story.variants.append(key)
        pos = est.position
        self.story.paths[key] = pos[_decimate(len(pos), 500)]
        self._log_static(f"world/{key}/path", rr.LineStrips3D([pos[_decimate(len(pos), 20000)]], colors=colour,
                                                               radii=rr.Radius.ui_points(1.5),
                                                               labels=[est.variant.label], show_labels=False))
        self._log_static(f"world/{key}/position",
                         rr.Points3D.from_fields(colors=colour, radii=rr.Radius.ui_points(6.0)))
        self._send(f"world/{key}/position", [_time(est.time)], rr.Points3D.columns(positions=pos), len(est.time))

        span = est.time[-1] - est.time[0] if len(est.time) > 1 else 0.0
        idx = _decimate(len(est.time), max(2, int(span * ELLIPSE_RATE_HZ)))
        half, angle = horizontal_ellipses(est.P_pos[idx])
        half3 = np.concatenate([half, np.full((len(idx), 1), 0.2)], axis=1)
        quat = np.zeros((len(idx), 4))  # xyzw: rotation about down (NED z) by the major axis' azimuth
        quat[:, 2], quat[:, 3] = np.sin(0.5 * angle), np.cos(0.5 * angle)
        self._log_static(f"world/{key}/ellipse", rr.Ellipsoids3D.from_fields(colors=colour, line_radii=0.15,
                                                                              fill_mode="MajorWireframe"))
        self._send(f"world/{key}/ellipse", [_time(est.time[idx])],
                   rr.Ellipsoids3D.columns(half_sizes=half3, centers=pos[idx], quaternions=quat), len(idx))

        label = est.variant.label
        if truth_time is not None:
            err = np.linalg.norm(est.position_at(truth_time)[:, :2] - np.asarray(truth_ned)[:, :2], axis=1)
            self._scalars(f"estimation/{key}/error", truth_time, err, [label], colors=[colour],
                          plot=("error", "horizontal error vs truth [m]", "estimate"), variant=key)
        for stream, inn in est.innovations.items():
            title, names, tab = INNOVATIONS.get(stream, (f"{stream} innovation", None, "sensors"))
            names = names if names is not None and len(names) == inn.nu.shape[1] else range(inn.nu.shape[1])
            self._scalars(f"estimation/{key}/innovation/{stream}", inn.time, inn.nu,
                          [f"{label}: {n}" for n in names], plot=(f"innovation/{stream}", title, tab), variant=key)
        self._scalars(f"estimation/{key}/ellipse_major", est.time[idx], half[:, 0], [label], colors=[colour],
                      plot=("ellipse_major", "0.99 horizontal ellipse, semi-major axis [m]", "uncertainty"),
                      variant=key)
        if est.model_prob is not None:
            self._scalars(f"estimation/{key}/model_prob", est.time, est.model_prob,
                          [f"{label}: P(model 1: GPS reliable)", f"{label}: P(model 2: GPS unreliable)"],
                          colors=[GPS_OK, GPS_FLAGGED],
                          plot=("model_prob", "IMM model probability [-]", "uncertainty", (-0.05, 1.05)), variant=key)
        if est.s_k is not None:
            self._scalars(f"estimation/{key}/s_k", est.s_k.time, est.s_k.values, [f"{label}: s_k"],
                          plot=("s_k", "AUKF-CS covariance scale s_k [-]", "uncertainty"), variant=key)
        for stream, t_rej in est.rejected_time.items():
            if len(t_rej):  # cumulative count of the samples the innovation gate rejected
                self._scalars(f"estimation/{key}/rejected/{stream}", t_rej, np.arange(1, len(t_rej) + 1),
                              [f"{label}: {stream}"],
                              plot=("rejected", "samples rejected by the innovation gate [count]", "uncertainty"),
                              variant=key)
        if est.wind is not None:
            self._scalars(f"estimation/{key}/wind", est.time, est.wind, [f"{label}: wind north", f"{label}: wind east"],
                          plot=WIND_PLOT, variant=key)
        if self.origin is not None:
            self._log_static(f"map/{key}", rr.GeoLineStrings(lat_lon=[self._geo(pos[_decimate(len(pos), MAP_POINTS)])],
                                                             colors=colour, radii=rr.Radius.ui_points(1.5)))

    def log_video(self, video: VideoInfo) -> None:
        """The clip as an asset with one frame reference per frame, on both timelines."""
        asset = rr.AssetVideo(path=video.path)
        self._log_static("video", asset)
        self.story.video = True
        ts_ns = asset.read_frame_timestamps_nanos()
        frames = np.arange(len(ts_ns))
        t = ts_ns * 1e-9 - video.video_offset
        self._send("video", [_time(t), rr.TimeColumn("frame", sequence=frames)],
                   rr.VideoFrameReference.columns_nanos(ts_ns), len(ts_ns))

    def log_detections(self, det: Detections, frame_times: np.ndarray, entity: str = "video/detections",
                       colour=None) -> None:
        """Boxes over the video, one partition per frame (empty partitions clear the previous boxes):
        the detections, and with guided detection the predicted pylon regions (``video/regions``) and the
        rejected candidates with their reason (``video/rejected``)."""
        n_frames = len(frame_times)
        frame = np.asarray(det.frame, dtype=int)
        if np.any(np.diff(frame) < 0) or (len(frame) and (frame.min() < 0 or frame.max() >= n_frames)):
            raise ValueError("detections: frame indices must be sorted and inside the video")
        lengths = np.bincount(frame, minlength=n_frames)
        half = 0.5 * np.asarray(det.sizes, float)
        kwargs = {"centers": np.asarray(det.mins, float) + half, "half_sizes": half}
        if det.labels:
            kwargs["labels"] = list(det.labels)
        if colour is not None:
            kwargs["colors"] = [colour] * len(frame)
        if len(frame) == 0:
            return
        self._send(entity, [_time(frame_times), rr.TimeColumn("frame", sequence=np.arange(n_frames))],
                   rr.Boxes2D.columns(**kwargs).partition(lengths), n_frames)

    def log_guide(self, regions: Detections, rejected: Detections, frame_times: np.ndarray) -> None:
        """Guided detection over the video: the predicted pylon regions (green) and the rejected candidates
        (red), each labelled (gate, pylon, range; colour and reason)."""
        self.log_detections(regions, frame_times, "video/regions", REGION_COLOUR)
        self.log_detections(rejected, frame_times, "video/rejected", REJECTED_COLOUR)

    def log_passages(self, time, text) -> None:
        """Passages found in the video as text events on the telemetry timeline."""
        time = np.asarray(time, dtype=float)
        self._send("video/passages", [_time(time)], rr.TextLog.columns(text=list(text)), len(time))
        self.story.passages = self.story.passages or len(time) > 0

    def log_document(self, entity: str, markdown: str) -> None:
        """A Markdown page (the pilot's sheet), static."""
        self._log_static(entity, rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN))
        self.story.documents.append(entity)

    def blueprint(self):
        """The default blueprint of what has been logged so far (:mod:`pipeline.stages.record_views`)."""
        return story_blueprint(self.story)

    # ---- end ------------------------------------------------------------------------------------------------

    def close(self) -> Path:
        """Write the footer and publish the file under its final name."""
        if not self._closed:
            self.rec.send_blueprint(self.blueprint(), make_active=True, make_default=True)
            self.rec.flush()
            self.rec.disconnect()
            os.chmod(self._tmp, 0o666 & ~UMASK)  # mkstemp made it 0600; outputs get the usual mode
            os.replace(self._tmp, self.path)
            self._closed = True
        return self.path

    def abort(self) -> None:
        """Drop the partial file (bad input or a crash while recording)."""
        if not self._closed:
            self.rec.disconnect()
            self._tmp.unlink(missing_ok=True)
            self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


def spawn_viewer(path: str | Path) -> None:
    """Open the Rerun viewer on a finished recording (needs a display)."""
    subprocess.Popen([sys.executable, "-m", "rerun", str(path)])


def rrd_rows(path: str | Path) -> Counter:
    """Rows per entity read back from an .rrd (every chunk, static and temporal)."""
    from rerun.chunk import RrdReader

    rows: Counter[str] = Counter()
    for chunk in RrdReader(path).stream():
        rows[chunk.entity_path] += chunk.num_rows
    return rows
