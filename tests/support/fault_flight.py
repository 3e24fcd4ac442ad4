"""A real-flight-like short log with one GPS fault, and the robust profile's filter over it.

The synthetic flight of tests/support/est_flight.py (16 s weaving climbing turn, GPS 5 Hz),
but tuned as the pipeline tunes a real log: the paper's Q2 (so the filter's velocity may
follow a drag-off, as on the real flight of issue 13), a GPS sigma of 2.5 m (the specs'), TAS
with the specs' 4.5 m/s wind budget, and the robust profile's FilterConfig (gate, jamming
budget, evidence from every sensor, the sequential GPS test).  ``window=False`` turns the
sequential test off: the code before it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from estimation import measurements as ms
from estimation.filters import FilterConfig, paper_Q2
from pipeline.io.sensor_specs import SensorSpecs
from pipeline.sim.faults import apply_faults, parse_faults
from pipeline.stages.estimate import profile_config
from tests.support.est_flight import SIG_BARO, SIG_EULER, SIG_GPS, SIG_TAS, filter_setup, make_flight

DURATION = 16.0
GPS_SIGMA = SensorSpecs().gps  # what the filter assumes (the flight's GPS noise is 2 m)


def flight_and_setup():
    f = make_flight(DURATION, seed=5)
    x0, P0, Q1, _ = filter_setup(f, seed=6)
    return f, (x0, P0, Q1, paper_Q2())


def streams_with_fault(f, fault):
    """AHRS, TAS (wind budget), baro and the faulted GPS (missing fixes dropped)."""
    pos3 = np.column_stack([f.gps, np.zeros(len(f.gps))])

    def position(t):
        return np.column_stack([f.truth_fn(np.asarray(t))[:, 7:9], np.zeros(len(t))])

    faults = parse_faults([fault] if fault else [], "test", "faults")
    fg = apply_faults(f.t_gps, pos3, position, SIG_GPS, faults, np.random.default_rng(0))
    ok = np.all(np.isfinite(fg.measured[:, :2]), axis=1)
    wind = SensorSpecs().tas_wind_sigma()
    return [ms.ahrs_stream(f.t_u, f.euler, SIG_EULER), ms.tas_stream(f.t_u, f.tas, SIG_TAS, wind_sigma=wind),
            ms.baro_stream(f.t_u, f.baro, SIG_BARO), ms.gps_stream(f.t_gps[ok], fg.measured[ok, :2], GPS_SIGMA)]


def robust_config(window=True, **kw) -> FilterConfig:
    """The robust profile's filter on these 16 states: without the GPS offset states (they need the wind
    states, 18; tests/support/offset_flight.py has them) and the velocity-error states (21), model 2 as white
    noise of the jamming budget."""
    specs = SensorSpecs()
    cfg = FilterConfig(**{**profile_config("robust", specs), "gps_offset": None, "velocity_error": None,
                          "imm_gps_scale": (specs.gps_jammed / specs.gps) ** 2}, **kw)
    return cfg if window else dataclasses.replace(cfg, gps_window=None)


def horizontal_error(f, res) -> np.ndarray:
    return np.linalg.norm(res.x[:, 7:9] - f.truth_fn(res.time)[:, 7:9], axis=1)


def flagged_fraction(f, res, start, end) -> tuple[float, int]:
    """IMM: share of the fault's GPS stamps with P(model 2) > 0.5, and the flagged stamps outside it."""
    flag = np.interp(f.t_gps, res.time, res.model_prob[:, 1]) > 0.5
    bad = (f.t_gps >= start) & (f.t_gps <= end)
    return float(flag[bad].mean()), int((flag & ~bad).sum())
