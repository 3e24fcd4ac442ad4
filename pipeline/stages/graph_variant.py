"""Smoother 4 ("smoother4", "smoother4_g"): the factor-graph smoother as a variant (docs/graph.md).

The same inputs and measurement streams as the filters (:class:`pipeline.stages.estimate.Problem`),
the same noise: Q1 per IMU sample, the bias random walks of the filters' Q2, the bias P0 of the
sensor specs; the camera fixes for "+ G".  The AHRS enters per sample as in the filters
(``GraphConfig.ahrs_time_constant`` = 0: docs/graph.md, "AHRS").  No wind states: the graph
leaves the TAS out (docs/graph.md, "TAS"), so the robust profile's 18-state x0 / P0 enter as their
16-state part.
"""

from __future__ import annotations

import numpy as np

from estimation import model
from pipeline.stages.results import Estimate, Variant

GRAPH = "graph"  # Variant.filter of Smoother 4


def offset_config(problem) -> dict:
    """GraphConfig keywords of the filters' jamming budget (the offset states' sigma and tau), from the profile's
    FilterConfig keywords: none where the profile has no offset states (paper; ``gps_jammed`` or ``gps_jam_drift``
    0), whose GraphConfig defaults then apply."""
    offset = problem.config.get("gps_offset")
    if offset is None:
        return {}
    sigma, tau = offset
    return {"gps_offset_sigma": float(sigma), "gps_offset_tau": float(tau)}


def run_graph(problem, camera: bool, **config):
    """Smoother 4 over a problem's flight (without / with the camera fixes); ``config``: GraphConfig fields."""
    from estimation.filters import FilterConfig
    from estimation.graph.smoother import GraphConfig, graph_smooth

    fc = FilterConfig()
    streams = list(problem.streams) + ([problem.camera] if camera and problem.camera is not None else [])
    if not any(s.name == "tas" for s in streams):  # a log without a pitot
        streams.append(ground_speed_stream(next(s for s in streams if s.name == "gps")))
    imu_period = float(np.median(np.diff(problem.t_u)))
    core = slice(0, model.N_STATE)  # no wind states in the graph (it uses the TAS for its starting path only)
    P0 = (problem.P0 if problem.P0 is not None else fc.P0)[core, core]
    config = {**offset_config(problem), **config}
    cfg = GraphConfig.from_filter_noise(problem.Q1, fc.Q2, fc.q2_period, P0, imu_period, **config)
    return graph_smooth(problem.t_u, problem.u, streams, problem.x0[core], cfg)


def ground_speed_stream(gps):
    """The GPS ground speed [m/s] between fixes as the "tas" stream of Smoother 4's starting path.

    Smoother 4 has no TAS factor: it uses the airspeed only to dead-reckon its initial guess between
    fixes, which the GPS factors then pull onto the fixes; the ground speed differs from it by the wind.
    """
    from estimation.measurements import tas_stream

    t, ne = np.asarray(gps.times, float), np.asarray(gps.values, float)
    speed = np.linalg.norm(np.diff(ne, axis=0), axis=1) / np.diff(t)
    return tas_stream(0.5 * (t[1:] + t[:-1]), speed, 1.0)


def to_estimate(variant: Variant, res, runtime: float) -> Estimate:
    return Estimate(variant=variant, time=res.time, x=res.x, P_pos=res.P_pos, runtime_s=runtime)
