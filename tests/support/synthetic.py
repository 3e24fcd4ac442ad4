"""Synthetic run results for testing evaluate/record/report without the simulator or the filters.

A circuit through the default track's gates at constant speed, GPS with a jammed
window, and fake variant estimates whose error and covariance are chosen per
variant. Only shapes and bookkeeping are exercised with these; the physics is
tested end to end on the simulator's race.
"""

from __future__ import annotations

from types import SimpleNamespace

import av
import numpy as np

from estimation.model import N_STATE
from pipeline.io.track import default_track_path, load_track
from pipeline.stages.results import VARIANTS, Detections, Estimate, Innovations, Signal


def track():
    return load_track(default_track_path())


def truth_path(trk, rate=50.0, speed=80.0):
    """A piecewise linear path through the gate centres at 20 m altitude; passages at the centres."""
    seq = trk.sequence()
    pts = np.array([trk.gate(g).centre + np.array([0, 0, -20.0]) for _, g in seq])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    t_nodes = np.concatenate([[0.0], np.cumsum(seg / speed)]) + 2.0
    t = np.union1d(np.arange(0.0, t_nodes[-1] + 2.0, 1.0 / rate), t_nodes)  # exact at the passages
    ned = np.stack([np.interp(t, t_nodes, pts[:, i]) for i in range(3)], axis=1)
    passages = SimpleNamespace(lap=np.array([lap for lap, _ in seq]), gate_id=np.array([g for _, g in seq]),
                               time=t_nodes, ned=pts)
    return t, ned, passages


def fake_estimate(variant, t, ned, bias_m, sigma_m, rng):
    x = np.zeros((len(t), N_STATE))
    x[:, 3] = 1.0
    x[:, 7:10] = ned + np.array([bias_m, 0.0, 0.0]) + rng.normal(0, 0.1, ned.shape)
    P = np.tile(np.diag([sigma_m**2, sigma_m**2, 4.0]), (len(t), 1, 1))
    t_gps = t[::10]
    inn = {"gps": Innovations(t_gps, rng.normal(0, 2, (len(t_gps), 2)), np.tile(4 * np.eye(2), (len(t_gps), 1, 1)))}
    s_k = Signal(t_gps, np.abs(rng.normal(1, 0.3, len(t_gps)))) if variant.filter == "aukf" else None
    prob = None
    if variant.filter == "imm":
        p2 = np.where((t > 10) & (t < 20), 0.9, 0.1)
        prob = np.stack([1 - p2, p2], axis=1)
    return Estimate(variant=variant, time=t, x=x, P_pos=P, innovations=inn, s_k=s_k, model_prob=prob)


def fake_estimates(t, ned, seed=0):
    rng = np.random.default_rng(seed)
    out = {}
    for v in VARIANTS:
        bias = 3.0 if v.camera else 30.0
        out[v.key] = fake_estimate(v, t, ned, bias, sigma_m=bias / 2, rng=rng)
    return out


def telemetry(t, ned, rng):
    imu = Signal(t, rng.normal(0, 1, (len(t), 6)))
    ahrs = Signal(t, rng.normal(0, 0.1, (len(t), 3)))
    baro = Signal(t[::2], -ned[::2, 2:3])
    tas = Signal(t[::2], np.full((len(t[::2]), 1), 80.0))
    gps = Signal(t[::10], ned[::10, :2] + rng.normal(0, 2, (len(t[::10]), 2)))
    return SimpleNamespace(imu=imu, ahrs=ahrs, baro=baro, tas=tas, gps=gps)


def write_clip(path, n_frames=12, size=(64, 48), fps=10):
    """A tiny H.264 MP4 without B-frames, PTS at 1/fps."""
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=fps)
        stream.width, stream.height = size
        stream.pix_fmt = "yuv420p"
        stream.options = {"bf": "0"}
        for i in range(n_frames):
            img = np.full((size[1], size[0], 3), 20 * i % 255, np.uint8)
            frame = av.VideoFrame.from_ndarray(img, format="rgb24")
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return np.arange(n_frames) / fps


def detections(n_frames):
    frame = np.array([1, 1, 2, 5, 5, 5, 9])
    frame = frame[frame < n_frames]
    n = len(frame)
    return Detections(frame=frame, mins=np.tile([10.0, 5.0], (n, 1)), sizes=np.tile([4.0, 20.0], (n, 1)),
                      labels=tuple(["blue"] * n))
