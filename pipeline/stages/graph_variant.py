"""Smoother 4 ("smoother4", "smoother4_g"): the factor-graph smoother as a variant (docs/graph.md).

The same inputs and measurement streams as the filters (:class:`pipeline.stages.estimate.Problem`),
the same noise: Q1 per IMU sample, the bias random walks of the filters' Q2, the bias P0 of the
sensor specs, and the IMU's scale and cross-axis error of the specs as a walk of the bias states
(:func:`scale_error_walks`); the camera fixes for "+ G".  The AHRS enters per sample as in the filters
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


def scale_error_walks(specs, airspeed: float) -> tuple[float, float]:
    """(accelerometer [(m/s^2)^2/s], gyro [(rad/s)^2/s]) bias-walk densities of the IMU's scale and cross-axis error.

    The accelerometer measures (I + E) f (E: entries of sigma s = ``accel_scale_error``): an error E f in the body
    frame, where the bias states live, that changes with the load.  The specs' physics (``SensorSpecs.
    velocity_error``, the UKFs' Q2): integrated over a manoeuvre it is a velocity error of sigma_v = 2 s V per axis,
    built over tau = ``manoeuvre_time``, so an acceleration error of sigma_a = sigma_v / tau per axis, renewed from
    one manoeuvre to the next: a first-order Gauss-Markov acceleration (sigma_a, tau), whose increments have the
    rate 2 sigma_a^2 / tau = 2 sigma_v^2 / tau^3 (0.047 (m/s^2)^2/s at 80 m/s).  The graph's accelerometer-bias
    random walk gets that rate on top of its own: locally the GM's increments, unbounded over a long gap (where it
    is conservative).  The gyro the same way: a 180 deg turn rotates the body by pi, an attitude error s_g pi over
    tau, a rate error sigma_w = s_g pi / tau, walk 2 sigma_w^2 / tau (1.8e-5 (rad/s)^2/s).  docs/graph.md, "IMU
    scale error"."""
    sigma_v, tau = specs.velocity_error(airspeed)
    if not tau > 0:  # manoeuvre_time 0: no scale-error process (as estimate.velocity_error: no states)
        return 0.0, 0.0
    sigma_w = specs.gyro_scale_error * np.pi / tau
    return float(2.0 * sigma_v**2 / tau**3), float(2.0 * sigma_w**2 / tau)


def _median_speed(streams) -> float:
    """The median of the "tas" stream (the pitot, or the GPS ground speed of a log without one) [m/s]."""
    tas = next(s for s in streams if s.name == "tas").values[:, 0]
    tas = tas[np.isfinite(tas)]
    return float(np.median(tas)) if len(tas) else 0.0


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
    scale = {}
    if getattr(problem, "specs", None) is not None:
        acc, gyro = scale_error_walks(problem.specs, _median_speed(streams))
        scale = {"scale_walk_acc": acc, "scale_walk_gyro": gyro}
    config = {**offset_config(problem), **scale, **config}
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
