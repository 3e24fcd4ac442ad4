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


def run_graph(problem, camera: bool, **config):
    """Smoother 4 over a problem's flight (without / with the camera fixes); ``config``: GraphConfig fields."""
    from estimation.filters import FilterConfig
    from estimation.graph.smoother import GraphConfig, graph_smooth

    fc = FilterConfig()
    streams = list(problem.streams) + ([problem.camera] if camera and problem.camera is not None else [])
    imu_period = float(np.median(np.diff(problem.t_u)))
    core = slice(0, model.N_STATE)  # no wind states in the graph (it uses the TAS for its starting path only)
    P0 = (problem.P0 if problem.P0 is not None else fc.P0)[core, core]
    specs = problem.baro_consider[0] if problem.baro_consider is not None else None  # robust profile's specs
    if specs is not None and hasattr(specs, "gps_offset"):  # the filters' jamming budget, for the offset states
        sigma, tau = specs.gps_offset()
        config = {"gps_offset_sigma": sigma, "gps_offset_tau": tau, **config}
    cfg = GraphConfig.from_filter_noise(problem.Q1, fc.Q2, fc.q2_period, P0, imu_period, **config)
    return graph_smooth(problem.t_u, problem.u, streams, problem.x0[core], cfg)


def to_estimate(variant: Variant, res, runtime: float) -> Estimate:
    return Estimate(variant=variant, time=res.time, x=res.x, P_pos=res.P_pos, runtime_s=runtime)
