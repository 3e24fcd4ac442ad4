"""The flown path as a pilot reads it: per sample geodetic position, speed, attitude, load and
the 0.99 ellipse; per gate passage the numbers of the pilot's sheet.

Everything is derived from one variant's estimate (the best available by default,
:data:`PREFERENCE`), the track and the telemetry's specific force.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from estimation import model
from estimation.constants import GRAVITY
from pipeline.stages.ellipses import horizontal_ellipses
from pipeline.stages.results import Estimate

# Without a truth to score against, the variant to export: the smoothers use every measurement
# before and after each instant, and camera fixes pin the path where GPS is jammed (Table 1).
# Smoother 4 + G (the factor graph) first: on every fault case of bench_graph.py, on an independent
# 11-gate race (telemetry + video fixes, paper-like jamming: 0.36 m RMSE against 3.4 m for Smoother
# 3 + G) and over 100 Monte Carlo races (median 0.31 m against 1.32 m) its path was the closest to
# the truth.  Without camera fixes Smoother 4 first too: median 0.63 m against 23.8 m (Smoother 3)
# over the 100 one-lap races, 0.959 against 0.841 coverage; on the three 2-lap races that end inside
# a jam it was better on two (28.1 vs 31.6 m, 44.5 vs 93.3 m) and worse on one (39.6 vs 28.3 m).
# The bearing variants after their camera-fix-only twins: from rendered video, with the detector's ends at
# their edges' 50 % points and the 20 deg span cut (docs/estimation.md "Pylon bearings", bench_bearings_video),
# Smoother 3 + B + G was better inside the jams of both evaluation clips (1.27 -> 0.74 m, 4.95 -> 2.31 m) and
# on solid-noon-pinhole's clean stretch (1.30 -> 1.16 m), but still worse on asymmetric-low_sun-pinhole's
# clean stretch (1.25 -> 1.52 m: bases in the low sun's glint on the water): not better everywhere, so not first.
PREFERENCE = ("smoother4_g", "smoother3_g", "smoother3_bg", "smoother1_g", "smoother2_g", "filter3_g", "filter1_g",
              "filter2_g", "smoother4", "smoother3", "smoother3_b", "smoother1", "smoother2", "filter3", "filter1",
              "filter2")
LATERAL_REACH = 2.0  # gate widths: a crossing of the gate's line farther from its centre is not a passage


def best_variant(estimates: dict[str, Estimate], key: str | None = None) -> Estimate:
    if key is not None:
        if key not in estimates:
            raise KeyError(key)
        return estimates[key]
    for k in PREFERENCE:
        if k in estimates:
            return estimates[k]
    return next(iter(estimates.values()))


def path_frame(est: Estimate, track, tel) -> pd.DataFrame:
    """One row per estimate sample: time, NED, lat/lon/alt, speed, roll/pitch/yaw [deg], load factor,
    0.99 horizontal ellipse (semi-major, semi-minor [m], orientation [deg from north])."""
    x = est.x
    lla = track.origin.to_geodetic(x[:, model.POS])
    euler = np.degrees(model.quaternion_to_euler(x[:, model.QUAT]))
    half, angle = horizontal_ellipses(est.P_pos)
    imu = tel.imu
    # load factor n = lift / weight = -(body z specific force) / g, the accelerometer corrected by the estimated bias
    az = np.interp(est.time, imu.time, imu.values[:, 2]) - x[:, model.BIAS_ACC.start + 2]
    return pd.DataFrame({
        "time": est.time, "north": x[:, 7], "east": x[:, 8], "down": x[:, 9],
        "lat": lla[:, 0], "lon": lla[:, 1], "alt": lla[:, 2],
        "speed": np.linalg.norm(x[:, model.VEL], axis=1),
        "roll": euler[:, 0], "pitch": euler[:, 1], "yaw": np.mod(euler[:, 2], 360.0),
        "load_factor": -az / GRAVITY,
        "ellipse_major": half[:, 0], "ellipse_minor": half[:, 1], "ellipse_angle": np.degrees(angle),
    })  # fmt: skip


@dataclass(frozen=True)
class Passage:
    lap: int
    gate_id: str
    time: float
    north: float
    east: float
    speed: float
    height: float  # above the water / ground plane of the gates (down = 0) [m]
    bank: float  # roll [deg]
    lateral: float  # from the gate centre along the gate line, + right of the flight direction [m]
    load_factor: float


def _crossings(path: pd.DataFrame, gate, normal) -> list[tuple[int, float]]:
    """Every crossing of the gate's vertical plane in the flight direction within its reach:
    (sample index, fraction to the next sample), in time order."""
    ne = path[["north", "east"]].to_numpy()
    s = (ne - gate.centre[:2]) @ normal
    lat = (ne - gate.centre[:2]) @ np.array([-normal[1], normal[0]])
    out = []
    for i in np.nonzero((s[:-1] <= 0) & (s[1:] > 0))[0]:
        f = -s[i] / (s[i + 1] - s[i])
        if abs(lat[i] + f * (lat[i + 1] - lat[i])) <= LATERAL_REACH * gate.width:
            out.append((int(i), float(f)))
    return out


def passages(path: pd.DataFrame, track) -> list[Passage]:
    """The race's gate passages along the path, in the order of ``track.sequence()``.

    A gate the path misses is skipped without losing the lap: each (lap, gate) takes the first
    crossing of its gate after the previous passage and before the next gate's first crossing."""
    cols = ["time", "north", "east", "speed", "down", "roll", "load_factor"]
    values = path[cols].to_numpy()
    t = values[:, 0]
    events = {gid: [(t[i] + f * (t[i + 1] - t[i]), i, f) for i, f in _crossings(path, track.gate(gid),
                                                                               track.normal(gid))]
              for gid in track.gates}
    seq = track.sequence()
    out, after = [], -np.inf
    for k, (lap, gid) in enumerate(seq):
        nxt = seq[k + 1][1] if k + 1 < len(seq) else None
        limit = min((e[0] for e in events.get(nxt, []) if e[0] > after), default=np.inf) if nxt else np.inf
        hit = next((e for e in events[gid] if after < e[0] < limit or (nxt == gid and e[0] > after)), None)
        if hit is None:
            continue
        _, i, f = hit
        v = values[i] + f * (values[i + 1] - values[i])
        normal = track.normal(gid)
        lateral = float((v[1:3] - track.gate(gid).centre[:2]) @ np.array([-normal[1], normal[0]]))
        out.append(Passage(lap, gid, float(v[0]), float(v[1]), float(v[2]), float(v[3]), float(-v[4]),
                           float(v[5]), lateral, float(v[6])))
        after = float(v[0])
    return out


def passages_frame(ps: list[Passage]) -> pd.DataFrame:
    frame = pd.DataFrame([p.__dict__ for p in ps], columns=list(Passage.__dataclass_fields__))
    frame["split"] = frame["time"].diff()
    return frame


def lap_times(frame: pd.DataFrame, track) -> pd.DataFrame:
    """Per lap: start (first gate of the lap), time to the next lap's start or, for the last lap, to
    its last gate (``complete`` says which).  A last lap with no gate after its start has no lap time (not
    0 s: a log ending at the start gate, a one-gate lap)."""
    first = track.order[0]
    starts = frame[frame["gate_id"] == first].set_index("lap")["time"]
    rows = []
    for lap in sorted(frame["lap"].unique()):
        if lap not in starts:
            continue
        nxt = starts.get(lap + 1)
        end = nxt if nxt is not None else frame[frame["lap"] == lap]["time"].max()
        if end <= starts[lap]:
            continue
        rows.append({"lap": int(lap), "start": float(starts[lap]), "time": float(end - starts[lap]),
                     "complete": nxt is not None})
    return pd.DataFrame(rows, columns=["lap", "start", "time", "complete"])
