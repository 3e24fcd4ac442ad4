"""The robust profile's filter on a short real-flight-like log with one GPS fault, 21 states.

The synthetic flight of tests/support/est_flight.py with a steady wind (3, -4) m/s, tuned as the
pipeline tunes a log: the robust profile's Q2 (``estimate.robust_Q2``: the specs' kinematic process noise,
wind and velocity-error states, 21 states; ``paper_q2=True``: the paper's Q2 on 18 states, the code before
it), TAS R = the gusts' white equivalent, GPS sigma 2.5 m (the specs'), and the robust profile's FilterConfig from the
sensor specs.  ``offset=False`` is the same profile with IMM model 2 as it was before the GPS offset
states: white GPS noise of the jamming budget (250 m).  No camera fixes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from estimation import measurements as ms
from estimation.filters import FilterConfig, paper_Q2
from pipeline.io.sensor_specs import SensorSpecs
from pipeline.sim.faults import apply_faults, parse_faults
from pipeline.stages.estimate import profile_config, robust_Q2
from tests.support import est_flight as ef

SPECS = SensorSpecs()


def flight(duration: float, paper_q2: bool = False):
    f = ef.make_flight(duration, seed=5, wind=(3.0, -4.0))
    x0, P0, Q1, _ = ef.filter_setup(f, seed=6)
    xw, Pw, Qw = ef.with_wind_states(x0, P0, paper_Q2(), wind_sigma=SPECS.wind_speed,
                                     wind_walk_var=SPECS.wind_walk**2 * 0.02)
    if not paper_q2:  # the robust profile's 21 states: the velocity error at the profile's sigma (config)
        xw, Pw, _ = ef.with_velocity_error(xw, Pw, Qw, profile_config("robust", SPECS)["velocity_error"][0])
        Qw = robust_Q2(SPECS)
    return f, (xw, Pw, Q1, Qw)


def streams(f, fault):
    pos3 = np.column_stack([f.gps, np.zeros(len(f.gps))])

    def position(t):
        return np.column_stack([f.truth_fn(np.asarray(t))[:, 7:9], np.zeros(len(t))])

    fg = apply_faults(f.t_gps, pos3, position, ef.SIG_GPS, parse_faults([fault], "test", "faults"),
                      np.random.default_rng(0))
    ok = np.all(np.isfinite(fg.measured[:, :2]), axis=1)
    gust = SPECS.tas_gust_sigma(70.0, 50.0)
    return [ms.ahrs_stream(f.t_u, f.euler, ef.SIG_EULER), ms.tas_stream(f.t_u, f.tas, ef.SIG_TAS, wind_sigma=gust),
            ms.baro_stream(f.t_u, f.baro, ef.SIG_BARO), ms.gps_stream(f.t_gps[ok], fg.measured[ok, :2], SPECS.gps)]


def config(Q2, offset=True, **kw) -> FilterConfig:
    prof = profile_config("robust", SPECS)
    if Q2.shape[0] != prof["Q2"].shape[0]:  # the paper's Q2 on 18 states: no velocity-error states
        prof["velocity_error"] = None
    cfg = FilterConfig(**{**prof, "Q2": Q2}, **kw)
    if offset:
        return cfg
    return dataclasses.replace(cfg, gps_offset=None, imm_gps_scale=(SPECS.gps_jammed / SPECS.gps) ** 2)


def errors(f, time, x, P_pos):
    """Horizontal error (K,) and whether the truth is inside the 0.99 ellipse (K,)."""
    from scipy.stats import chi2

    d = x[:, 7:9] - f.truth_fn(time)[:, 7:9]
    nees = np.einsum("ki,kij,kj->k", d, np.linalg.inv(P_pos[:, :2, :2]), d)
    return np.hypot(d[:, 0], d[:, 1]), nees <= chi2.ppf(0.99, 2)
