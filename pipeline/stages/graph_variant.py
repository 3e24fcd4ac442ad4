"""Smoother 4 ("smoother4", "smoother4_g"): the factor-graph smoother as a variant (docs/graph.md).

The same inputs and measurement streams as the filters (:class:`pipeline.stages.estimate.Problem`),
the same noise: Q1 per IMU sample, the bias random walks of the filters' Q2, the bias P0 of the
sensor specs; the camera fixes for "+ G".  The AHRS enters per sample as in the filters
(``GraphConfig.ahrs_time_constant`` = 0: docs/graph.md, "AHRS").
"""

from __future__ import annotations

import numpy as np

from pipeline.stages.results import Estimate, Variant

GRAPH = "graph"  # Variant.filter of Smoother 4


def run_graph(problem, camera: bool, **config):
    """Smoother 4 over a problem's flight (without / with the camera fixes); ``config``: GraphConfig fields."""
    from estimation.filters import FilterConfig
    from estimation.graph.smoother import GraphConfig, graph_smooth

    fc = FilterConfig()
    streams = list(problem.streams) + ([problem.camera] if camera and problem.camera is not None else [])
    imu_period = float(np.median(np.diff(problem.t_u)))
    cfg = GraphConfig.from_filter_noise(problem.Q1, fc.Q2, fc.q2_period, problem.P0 if problem.P0 is not None
                                        else fc.P0, imu_period, **config)
    return graph_smooth(problem.t_u, problem.u, streams, problem.x0, cfg)


def to_estimate(variant: Variant, res, runtime: float) -> Estimate:
    return Estimate(variant=variant, time=res.time, x=res.x, P_pos=res.P_pos, runtime_s=runtime)
