"""Glue from telemetry and camera fixes to the estimation API, and the twelve variants of Table 1.

Stage: ``Telemetry`` (+ camera fixes) -> measurement streams, the initial state,
Q1 and R from the sensor specifications (:mod:`pipeline.io.sensor_specs`) -> forward runs
of Filters 1-3 (UKF, AUKF-CS, IMM), backward runs and the two-filter smoother for
Smoothers 1-3, each without and with the camera fixes ("+ G").  Results are
converted into :class:`pipeline.results.Estimate`.

Initial state at the first instant where IMU, AHRS, baro and GPS all have data:
attitude from the AHRS sample there; NED position and velocity at the start from a
straight-line fit of the GPS track (and the baro altitude) over the first ``INIT_WINDOW``
seconds after the displacement the IMU's acceleration (rotated by the AHRS attitude)
makes over the window is taken off (:func:`_inertial_displacement`: the airplane may be
pulling g already), the velocity rotated into body axes (TAS along body x when GPS has
too few fixes).  Biases start at zero.  P0: the paper's 5 Q2 for the
kinematic states, the turn-on biases of the sensor specs for the bias states
(:func:`initial_covariance`; docs/estimation.md, "Tuning from the sensor specs").

One forward run per filter serves both "Filter i" and "Smoother i"; the runs are
independent, so they can go to a process pool (``jobs``).
"""

from __future__ import annotations

import dataclasses
import time as _time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from estimation import model
from estimation.constants import GRAVITY as G0
from pipeline.errors import RacepathError
from pipeline.io.sensor_specs import SensorSpecs, white_equivalent
from pipeline.stages import graph_variant
from pipeline.stages.progress import stage
from pipeline.stages.results import VARIANTS, Estimate, Innovations, Signal, Variant

PROFILES = ("robust", "paper")
INIT_WINDOW = 2.0  # s of GPS/baro used to fit the initial position and velocity
# Longest IMU gap the filters dead-reckon across (inputs interpolated linearly over it): a race airplane's
# sustained 3 g of maneuvering (~30 m/s^2) moves it 0.5 a T^2 = 15 m off the interpolated path in T = 1 s,
# about the 5-sigma gate of the position sigma the paper's velocity noise (7 m/s/sqrt(s)) builds in that time
# (5 q sqrt(T^3 / 3) = 20 m); at 2 s it is 60 m against 57 m and the fixes after the gap start to be gated out.
# Measured (1-lap race, UKF): dropouts of 0.5 / 1 s keep 2.2 / 2.6 m RMSE, 2 s gives 49 m, 5 s diverges (1.9 km).
IMU_GAP_MAX = 1.0  # s
# Attitude error [deg, 1 sigma per axis] at the start of a log without an AHRS (attitude_without_ahrs): the
# course for the heading is off by the crab (wind / airspeed: 6 / 80 m/s = 4 deg), the coordinated-turn bank
# by a slipping turn's few degrees and by the course-rate noise of 2 s of 2 m GPS fixes at ~80 m/s (~3 deg),
# the pitch by the accelerometer's turn-on bias (0.2 m/s^2: 1.2 deg) and the noise of the GPS speed change;
# 10 deg bounds each.
ATTITUDE_PRIOR = 10.0
MIN_INIT_FIXES = 3


@dataclass
class Problem:
    """Everything a filter run needs, picklable (for a process pool)."""

    t_u: np.ndarray
    u: np.ndarray
    streams: list  # MeasurementStream without camera
    camera: object | None  # the camera MeasurementStream, or None
    x0: np.ndarray
    Q1: np.ndarray
    P0: np.ndarray | None = None  # None: the paper's 5 Q2
    profile: str = "robust"
    config: dict = field(default_factory=dict)  # FilterConfig keywords of the profile (profile_config)
    # robust profile: (SensorSpecs, t_start): the baro's slow error added to every estimate's vertical variance
    baro_consider: tuple | None = None
    bearings: object | None = None  # the pylon-bearing MeasurementStream ("+ B", pipeline.stages.bearings), or None
    specs: SensorSpecs | None = None  # the sensor specs it was built from (Smoother 4's scale-error walk)


NOMINAL_AIRSPEED = 80.0  # m/s: a race airplane's speed (300 km/h) when no log is at hand (build_problem: the log's)
# m/s: below it nothing this tool serves flies: the clean stall speed of the slowest light aircraft (a Cessna 152,
# 40 kt = 20.6 m/s); race and aerobatic airplanes stall at 55-60 kt.  A sample slower than it is on the ground.
MIN_FLYING_SPEED = 20.0


def profile_config(profile: str, specs: SensorSpecs, airspeed: float = NOMINAL_AIRSPEED, ahrs: bool = True) -> dict:
    """FilterConfig keywords of an estimation profile.

    ``paper``: the paper's filters exactly (no gate, IMM model 2 = GPS R x100, model likelihood from
    the GPS block, backward IMM from gamma_0).  ``robust`` (default): every sample gated at
    ``specs.innovation_gate`` sigma, model 2 = a GPS offset of the jamming budget (``specs.gps_offset()``,
    :mod:`estimation.gps_offset`) plus the jammed receiver's white noise ``specs.gps_jammed_noise``,
    model likelihood from every sensor, backward IMM from the forward filter's final model
    probabilities, the sequential GPS test over ``specs.gps_consistency_window``, the two wind states and the
    three velocity-error states (21 states: :func:`velocity_error`, Q2 of :func:`robust_Q2`; docs/estimation.md,
    "Profiles").  A log without an AHRS (``ahrs`` False) gets no velocity-error states but their long-time bound
    as a position walk, 2 sigma^2 tau per axis (the model before the states): its attitude is observed only
    through the GPS track, the UKF's attitude covariance is not credible there (measured on a clean 1-lap race:
    2 deg of yaw sigma against a 7 deg error after 3 s), and with the states the position followed the wrong
    attitude until the GPS was gated out (7 s; tests/pipeline/io/test_telemetry_field.py).
    """
    if profile == "paper":
        return {}
    if profile == "robust":
        if not specs.gps_jammed_noise > 0:
            raise RacepathError("sensor specs: 'gps_jammed_noise' must be positive (the jammed GPS's white noise)")
        offset = specs.gps_offset() if specs.gps_jammed > 0 and specs.gps_jam_drift > 0 else None  # 0: states off
        verr = velocity_error(specs, airspeed)
        walk = 0.0
        if not ahrs and verr is not None:  # the states' long-time bound instead: 2 sigma^2 tau
            walk, verr = 2.0 * verr[0] ** 2 * verr[1], None
        # camera fixes are never gated: in a jammed window they are the absolute reference an over-
        # confident dead-reckoned state would otherwise veto (measured: 2 of 9 fixes of the 1-lap demo
        # rejected, Filter 3 + G no better than Filter 3); vision drops its own outliers (misfit, association)
        return {"gate_sigma": float(specs.innovation_gate), "gate_exempt": ("camera",),
                "imm_gps_scale": (specs.gps_jammed_noise / specs.gps) ** 2, "gps_offset": offset,
                "imm_evidence": "all", "backward_imm_prior": "forward", "Q2": robust_Q2(specs, verr is not None, walk),
                "velocity_error": verr, "gps_window": float(specs.gps_consistency_window) or None}  # 0: the test off
    raise RacepathError(f"unknown estimation profile '{profile}' (choose from {', '.join(PROFILES)})")


def has_wind(profile: str) -> bool:
    """True for the profiles whose filters carry the wind states (estimation.model.WIND)."""
    return profile == "robust"


def velocity_error(specs: SensorSpecs, airspeed: float) -> tuple[float, float] | None:
    """(sigma [m/s], tau [s]) of the robust profile's velocity-error states (``SensorSpecs.velocity_error`` at the
    log's median ``airspeed``; estimation.velocity_error), or None when the specs give it no size (no scale
    error, or a log at rest): then the filters carry 18 states."""
    sigma, tau = specs.velocity_error(airspeed)
    return (float(sigma), float(tau)) if sigma > 0 and tau > 0 else None


Q2_FLOOR = 1e-3  # m (m/s) per q2_period step: the body velocities' and the position's own process noise (robust_Q2)


def robust_Q2(specs: SensorSpecs, verr: bool = True, position_walk: float = 0.0) -> np.ndarray:
    """Q2 (21, 21) per q2_period (``verr``: the velocity-error states; (18, 18) without): the paper's for the
    biases, the specs' for the attitude (``SensorSpecs.attitude_walk``, the gyro's scale and cross-axis error),
    the specs' wind random walk for w_N, w_E, floors for the velocity and the position, none for the
    velocity error (estimation.velocity_error adds its exact step noise).

    Velocity and position (docs/estimation.md, "The velocity error as states"; pipeline.io.sensor_specs): the
    IMU's unmodelled scale and cross-axis error leaves a *bounded* velocity error, a first-order
    Gauss-Markov process of sigma 2 s V per axis and correlation time ``manoeuvre_time``
    (``SensorSpecs.velocity_error``), carried by the three velocity-error states that feed the position:
    x_E, y_E, z_E get no walk of their own.  The body velocities u, v, w have no error source of their own
    beyond Q1 (eq. 7 is exact kinematics).  Both get Q2_FLOOR^2 per step, a floor for the square root's
    conditioning (a log at rest has no velocity error).  The paper's gave u, v a 7 m/s/sqrt(s)
    random walk (the estimate followed a 33 m/s drag-off with white innovations, "Recovery") and w
    0.57 m/s/sqrt(s), a walk whose position sigma grows as t^1.5 in dead reckoning: 2-5 x the real error
    over a 10-30 s GPS gap.
    """
    from estimation.filters import FilterConfig, paper_Q2

    n = model.N_STATE_VERR if verr else model.N_STATE_WIND
    Q2 = np.zeros((n, n))
    Q2[: model.N_STATE, : model.N_STATE] = paper_Q2()
    v, p = np.arange(model.VEL.start, model.VEL.stop), np.arange(model.POS.start, model.POS.stop)
    Q2[v, v] = Q2_FLOOR**2
    Q2[p, p] = max(position_walk * FilterConfig.q2_period, Q2_FLOOR**2)  # position_walk [m^2/s]: profile_config
    e = np.arange(model.QUAT.start, model.QUAT.stop)  # a rotation's angle variance per axis = 4 x a component's
    Q2[e, e] = specs.attitude_walk() / 4.0 * FilterConfig.q2_period
    Q2[model.WIND, model.WIND] = np.diag(specs.wind_Q(FilterConfig.q2_period))
    return Q2


def median_airspeed(tel) -> float:
    """The log's median true airspeed [m/s] while flying; without a pitot the median GPS ground speed (the wind
    is small against a race's speed); NOMINAL_AIRSPEED when neither has two samples.

    Only samples above MIN_FLYING_SPEED count (taxiing, the run-up and a pitot at rest are not flight; a
    log that never exceeds it is taken whole): the speed is the scale of the velocity change a turn makes,
    which the IMU's scale error turns into velocity error (robust_Q2)."""
    tas = tel.tas.values[:, 0] if len(tel.tas) else np.empty(0)
    tas = tas[np.isfinite(tas)]
    if len(tas):
        return _median_flying(tas)
    ok = _finite_rows(tel.gps)
    t, ne = tel.gps.time[ok], tel.gps.values[ok]
    if len(t) < 2:
        return NOMINAL_AIRSPEED
    dt = np.diff(t)
    good = dt > 0
    return _median_flying(np.hypot(*(np.diff(ne, axis=0)[good] / dt[good, None]).T))


def _median_flying(speed) -> float:
    flying = speed[speed > MIN_FLYING_SPEED]
    return float(np.median(flying if flying.size else speed))


def _fit_line(t, y, t0):
    """Least-squares value and slope at t0 of y(t) (n,) or (n, m)."""
    A = np.stack([np.ones_like(t), t - t0], axis=1)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return coef[0], coef[1]


def attitude_without_ahrs(tel, t0: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] at t0 of a log without an AHRS, from the GPS track and the accelerometer.

    A quadratic fit of the GPS track over the first INIT_WINDOW seconds gives the velocity v and the
    acceleration a at t0: yaw = the course (the crab, wind/airspeed ~ 4 deg, is its error), roll = the bank
    of a coordinated turn at that course rate, atan(|v| chi' / g); pitch from the accelerometer's x axis less
    the GPS speed change, asin((A_x - dV/dt) / g).  Their errors: ATTITUDE_PRIOR.
    """
    g = (tel.gps.time >= t0) & (tel.gps.time <= t0 + INIT_WINDOW) & np.all(np.isfinite(tel.gps.values), axis=1)
    if g.sum() < MIN_INIT_FIXES:
        raise RacepathError(f"{tel.source}: no AHRS and fewer than {MIN_INIT_FIXES} GPS fixes in the first "
                            f"{INIT_WINDOW:g} s: no initial attitude")
    c = np.polynomial.polynomial.polyfit(tel.gps.time[g] - t0, tel.gps.values[g], 2)
    v, a = c[1], 2.0 * c[2]
    speed = max(float(np.hypot(*v)), 1.0)
    course_rate = (v[0] * a[1] - v[1] * a[0]) / speed**2
    first = (tel.imu.time >= t0) & (tel.imu.time <= t0 + 0.2)
    ax = float(np.mean(tel.imu.values[first, 0])) if first.any() else 0.0
    dv = float(np.dot(v, a)) / speed
    pitch = float(np.arcsin(np.clip((ax - dv) / G0, -1.0, 1.0)))
    return float(np.arctan(speed * course_rate / G0)), pitch, float(np.arctan2(v[1], v[0]))


def initial_state(tel, t0: float) -> np.ndarray:
    """x_0|0 from the first samples (module docstring); without an AHRS, :func:`attitude_without_ahrs`."""
    x0 = np.zeros(model.N_STATE)
    ahrs_t, ahrs_v = tel.ahrs.time, tel.ahrs.values
    if len(ahrs_t):
        k = min(int(np.searchsorted(ahrs_t, t0)), len(ahrs_t) - 1)
        roll, pitch, yaw = ahrs_v[k]
    else:
        roll, pitch, yaw = attitude_without_ahrs(tel, t0)
    e = model.euler_to_quaternion(roll, pitch, yaw)
    x0[model.QUAT] = e
    g = (tel.gps.time >= t0) & (tel.gps.time <= t0 + INIT_WINDOW) & np.all(np.isfinite(tel.gps.values), axis=1)
    b = (tel.baro.time >= t0) & (tel.baro.time <= t0 + INIT_WINDOW) & np.isfinite(tel.baro.values[:, 0])
    if b.sum() >= 2:
        alt0, climb = _fit_line(tel.baro.time[b], tel.baro.values[b, 0], t0)
    else:
        alt0, climb = float(np.interp(t0, tel.baro.time, tel.baro.values[:, 0])), 0.0
    R = model.rotation_body_to_ned(e)
    if g.sum() >= MIN_INIT_FIXES:
        tg = tel.gps.time[g]
        D = _inertial_displacement(tel, t0, t0 + INIT_WINDOW)  # the window of the GPS and baro fits
        if D is not None:  # p(t) - D(t) = p0 + v0 (t - t0) exactly: the line through it gives p0 and v0 at t0
            ne0, v_ne = _fit_line(tg, tel.gps.values[g] - D(tg)[:, :2], t0)
            if b.sum() >= 2:  # the baro altitude the same way (altitude = -z)
                tb = tel.baro.time[b]
                alt0, climb = _fit_line(tb, tel.baro.values[b, 0] + D(tb)[:, 2], t0)
        else:
            ne0, v_ne = _fit_line(tg, tel.gps.values[g], t0)
            if len(tg) >= 5:  # a quadratic removes the chord's offset from a curving path at t0
                ne0 = np.polynomial.polynomial.polyfit(tg - t0, tel.gps.values[g], 2)[0]
        x0[model.VEL] = R.T @ np.array([v_ne[0], v_ne[1], -climb])
    else:
        first = int(np.argmax(np.all(np.isfinite(tel.gps.values), axis=1)))
        ne0 = tel.gps.values[first]
        tas = float(np.interp(t0, tel.tas.time, tel.tas.values[:, 0]))
        x0[model.VEL] = [tas, 0.0, 0.0]
    x0[model.POS] = [ne0[0], ne0[1], -alt0]
    return x0


def _inertial_displacement(tel, t0: float, t1: float):
    """D(t) (n, 3) [m, NED]: the displacement the measured acceleration alone makes from t0 with zero initial
    velocity, D(t) = int_t0^t (t - s) a(s) ds with a = R(AHRS attitude) f + g; None without IMU and AHRS samples
    over [t0, t1].

    A race airplane starting a log mid-turn pulls 5-9 g: over the fit window (INIT_WINDOW) its velocity turns and
    changes by tens of m/s, so a straight line through the GPS fixes is the window's mean velocity, not the one at
    t0 (measured: 5 m/s off on an excerpt that starts in a turn, against a P0 of 2.2 m/s).  With D subtracted
    the fixes lie on p0 + v0 (t - t0) up to the IMU's and AHRS's errors: a turn-on accelerometer bias b adds
    b T / 2 to v0 (0.3 m/s at 0.3 m/s^2), an attitude error of 1 deg on 6 g 1 m/s."""
    imu = (tel.imu.time >= t0) & (tel.imu.time <= t1) & _finite_rows(tel.imu)
    ahrs = _finite_rows(tel.ahrs) if len(tel.ahrs) else np.zeros(0, dtype=bool)
    if imu.sum() < 2 or ahrs.sum() < 2:
        return None
    from estimation.graph.initial import slerp_quaternions

    t = tel.imu.time[imu]
    q = slerp_quaternions(tel.ahrs.time[ahrs], model.euler_to_quaternion(*tel.ahrs.values[ahrs].T), t)
    a = np.einsum("kij,kj->ki", model.rotation_body_to_ned(q), tel.imu.values[imu, :3]) + np.array([0.0, 0.0, G0])
    dt = np.diff(t)[:, None]
    v = np.vstack([np.zeros(3), np.cumsum(0.5 * (a[1:] + a[:-1]) * dt, axis=0)])  # from rest at t[0]
    d = np.vstack([np.zeros(3), np.cumsum(0.5 * (v[1:] + v[:-1]) * dt, axis=0)])

    def D(times):  # t[0] is t0's IMU sample (t0: the first instant with every sensor)
        return np.column_stack([np.interp(times, t, d[:, i]) for i in range(3)])

    return D


def _finite_rows(series) -> np.ndarray:
    return np.all(np.isfinite(series.values), axis=1)


def require_attitude(tel, what: str = "the vision") -> None:
    """A log without an AHRS raises for ``what`` needs its attitude (the vision's bearings)."""
    if not len(tel.ahrs):
        raise RacepathError(f"{tel.source}: no AHRS (roll, pitch, yaw): {what} needs its attitude; without a "
                            f"video the filters run on IMU, GPS, baro and airspeed alone")


def build_problem(tel, fixes: pd.DataFrame | None, specs: SensorSpecs, profile: str = "robust",
                  bearings: pd.DataFrame | None = None, bearings_white: bool = True) -> Problem:
    """Inputs, measurement streams and the initial state of a telemetry log (+ camera fixes, + the pylon
    bearings table of pipeline.io.bearings), for a profile.  ``bearings_white``: the bearings' errors are the
    detector's, correlated from frame to frame (weighed by their white equivalent, pipeline.stages.bearings);
    False for errors drawn white (the Monte Carlo's truth-drawn bearings)."""
    config = profile_config(profile, specs, median_airspeed(tel), ahrs=bool(len(tel.ahrs)))
    from estimation.measurements import ahrs_stream, baro_stream, camera_stream, gps_stream, tas_stream

    for name in ("imu", "baro", "gps"):
        if len(getattr(tel, name)) < 2:
            raise RacepathError(f"{tel.source}: sensor '{name}' has fewer than 2 samples; cannot estimate")
    if specs.gps_latency:  # fixes stamped on arrival: back to their measurement time
        tel = dataclasses.replace(tel, gps=dataclasses.replace(tel.gps, time=tel.gps.time - specs.gps_latency))
    gps_ok = _finite_rows(tel.gps)
    if not gps_ok.any():
        raise RacepathError(f"{tel.source}: no GPS fix; the filters need at least one to start")
    t0 = max(tel.imu.time[0], tel.ahrs.time[0] if len(tel.ahrs) else -np.inf, tel.baro.time[0],
             tel.gps.time[gps_ok][0])
    imu_ok = _finite_rows(tel.imu) & (tel.imu.time >= t0)
    t_u, u = tel.imu.time[imu_ok], tel.imu.values[imu_ok]
    if len(t_u) < 2:
        raise RacepathError(f"{tel.source}: no IMU samples after the first GPS fix at t = {t0:.3f} s")
    steps = np.diff(t_u)
    long = np.flatnonzero(steps > IMU_GAP_MAX)
    if len(long):
        k = long[int(np.argmax(steps[long]))]
        raise RacepathError(
            f"{tel.source}: the IMU has {len(long)} gap(s) longer than {IMU_GAP_MAX:g} s, the longest {steps[k]:.2f} s "
            f"from t = {t_u[k]:.3f} to {t_u[k + 1]:.3f} s: the filters cannot dead-reckon across it; cut the log "
            f"into flights at the gaps (racepath telemetry lists them)"
        )
    x0 = initial_state(tel, t_u[0])
    wind = has_wind(profile)
    if wind:  # zero mean wind: its direction is unknown (P0: SensorSpecs.wind_P0)
        x0 = np.r_[x0, 0.0, 0.0]
    verr = config.get("velocity_error")
    if verr is not None:  # zero mean velocity error, its stationary sigma (initial_covariance)
        x0 = np.r_[x0, 0.0, 0.0, 0.0]
    from_baro = getattr(tel, "altitude", "baro") == "baro"
    if not from_baro:  # no baro: the GNSS height, white at its own sigma (no baro offset/drift)
        alt_sigma = specs.gps_vertical
    else:
        alt_sigma = specs.baro_sigma(float(t_u[-1] - t_u[0])) if profile == "paper" else specs.baro
    streams = [
        baro_stream(tel.baro.time, tel.baro.values[:, 0], alt_sigma),
        gps_stream(tel.gps.time[gps_ok], tel.gps.values[gps_ok],
                   specs.gps if profile == "paper" else gps_sigmas(tel, specs)[gps_ok, None, None] ** 2 * np.eye(2)),
    ]
    if len(tel.ahrs):  # a log without an AHRS: attitude from the IMU, observed through GPS, TAS and baro
        streams.insert(0, ahrs_stream(tel.ahrs.time, tel.ahrs.values, ahrs_covariances(tel, t_u, u, specs)))
    if len(tel.tas):  # a log without a pitot: no airspeed (the wind states then keep their prior)
        streams.insert(1, tas_stream(tel.tas.time, tel.tas.values[:, 0], specs.tas,
                                     wind_sigma=_tas_wind_sigma(tel, specs, wind)))
    camera = None
    if fixes is not None and len(fixes):
        cov = np.stack([fixes["cov_nn"], fixes["cov_ne"], fixes["cov_ne"], fixes["cov_ee"]], axis=1)
        camera = camera_stream(fixes["time"].to_numpy(float), fixes[["north", "east"]].to_numpy(float),
                               cov.reshape(-1, 2, 2))
    bearing = None
    if bearings is not None and len(bearings):
        from pipeline.stages.bearings import bearing_stream

        # the altitude's slow error the bearings see (pipeline.stages.bearings, module docstring): the baro's
        # offset and drift, which the filters' altitude follows (the paper profile's white budget as well)
        altitude = None
        if from_baro and len(tel.ahrs):
            t_start = float(t_u[0])
            altitude = ((tel.ahrs.time, tel.ahrs.values), lambda t: specs.baro_bias_variance(t - t_start))
        from pipeline.stages.bearings import WHITE_PX

        bearing = bearing_stream(bearings, gyro=(t_u, u[:, 3:6]), altitude=altitude,
                                 white=WHITE_PX if bearings_white else None)
    return Problem(t_u=t_u, u=u, streams=streams, camera=camera, x0=x0, Q1=specs.Q1(_rate(t_u)),
                   P0=initial_covariance(specs, wind, attitude=not len(tel.ahrs), velocity_error=verr,
                                         speed=float(np.linalg.norm(x0[model.VEL]))),
                   profile=profile, config=config,
                   baro_consider=None if profile == "paper" or not from_baro else (specs, float(t_u[0])),
                   bearings=bearing, specs=specs)


def baro_consider_variance(problem: Problem, time) -> np.ndarray:
    """The baro's slow error (offset, drift: ``SensorSpecs.baro_bias_variance``) that the robust profile adds
    to a run's vertical variance at ``time`` [m^2] (no filter state carries it); 0 where the profile has none."""
    time = np.asarray(time, dtype=float)
    if problem.baro_consider is None:
        return np.zeros_like(time)
    specs, t_start = problem.baro_consider
    return specs.baro_bias_variance(time - t_start)


def _add_baro_consider(problem: Problem, est: Estimate) -> Estimate:
    """The baro's slow error on the vertical variance (:func:`baro_consider_variance`)."""
    if problem.baro_consider is not None:
        est.P_pos = np.array(est.P_pos, dtype=float, copy=True)
        est.P_pos[:, 2, 2] += baro_consider_variance(problem, est.time)
    return est


def _tas_wind_sigma(tel, specs: SensorSpecs, wind: bool) -> float:
    """The wind part of the TAS R [m/s]: without wind states the whole along-track wind (the paper's
    model, :meth:`SensorSpecs.tas_wind_sigma`), with them only the gusts they do not follow, at the
    log's median airspeed (:meth:`SensorSpecs.tas_gust_sigma`)."""
    rate = _rate(tel.tas.time)
    if not wind:
        return float(white_equivalent(specs.tas_wind_sigma(), specs.wind_time_constant, rate))
    return specs.tas_gust_sigma(median_airspeed(tel), rate)


def gps_sigmas(tel, specs: SensorSpecs) -> np.ndarray:
    """GPS horizontal sigma [m] per fix: the specs' open-sky figure, scaled by the receiver's HDOP when logged.

    The receiver's horizontal error is HDOP x its range error (UERE); at the open-sky
    ``gps_hdop_nominal`` that is ``specs.gps``, so a fix reported at HDOP h gets
    ``specs.gps * max(h / nominal, 1)`` (robust profile; the paper uses one sigma).  A fix with
    fewer than 4 satellites reported has no position solution: it gets NaN (skipped, counted).
    """
    sigma = np.full(len(tel.gps), float(specs.gps))
    raw = getattr(tel, "gps_raw", None)
    if raw is None:
        return sigma
    names = raw.names
    if "gps_hdop" in names:
        h = raw.column("gps_hdop")
        sigma = np.where(np.isfinite(h), sigma * np.maximum(h / specs.gps_hdop_nominal, 1.0), sigma)
    if "gps_sats" in names:
        sigma = np.where(raw.column("gps_sats") < 4, np.nan, sigma)
    return sigma


def _rate(t: np.ndarray) -> float:
    """Median sample rate [Hz] of a stream's stamps."""
    return 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else 1.0


def initial_covariance(specs: SensorSpecs, wind: bool = False, attitude: bool = False,
                       velocity_error: tuple | None = None, speed: float = NOMINAL_AIRSPEED) -> np.ndarray:
    """P_0|0: the paper's 5 Q2 for the kinematic states, the sensor's turn-on biases for the bias states,
    with ``wind`` (18 states) the specs' wind prior for w_N, w_E; with ``attitude`` (a log without an AHRS)
    ATTITUDE_PRIOR per axis added on the quaternion (a rotation angle theta moves e1..e3 by theta / 2) and the
    body velocity's share of it: u, v, w are the GPS velocity rotated by that attitude, so an attitude error
    theta turns them by speed x theta (14 m/s at 80 m/s and 10 deg; before, their 2.2 m/s held a 30 m/s error
    and the GPS was gated out after 7 s: tests/pipeline/io/test_telemetry_field.py); with
    ``velocity_error`` (sigma, tau) (21 states, needs ``wind``) the Gauss-Markov error's stationary sigma^2 per
    axis (the error at the start is one draw of the process)."""
    from estimation.filters import FilterConfig

    n = model.N_STATE_VERR if velocity_error is not None else model.N_STATE_WIND if wind else model.N_STATE
    P0 = np.zeros((n, n))
    P0[: model.N_STATE, : model.N_STATE] = FilterConfig().P0
    b = np.r_[model.BIAS_ACC.start:model.BIAS_GYRO.stop]
    P0[b, b] = specs.bias_P0()
    if wind:
        P0[model.WIND, model.WIND] = np.diag(specs.wind_P0())
    if velocity_error is not None:
        P0[model.VERR, model.VERR] = velocity_error[0] ** 2 * np.eye(3)
    if attitude:
        P0[model.QUAT, model.QUAT] += np.eye(4) * (0.5 * np.radians(ATTITUDE_PRIOR)) ** 2
        P0[model.VEL, model.VEL] += np.eye(3) * (speed * np.radians(ATTITUDE_PRIOR)) ** 2
    return P0


def ahrs_covariances(tel, t_u: np.ndarray, u: np.ndarray, specs: SensorSpecs) -> np.ndarray:
    """AHRS R (n, 3, 3) [rad^2]: the specs' dynamic accuracy plus the high-g-turn error.

    The turn error follows the measured load factor |A|/g (IMU, interpolated to the AHRS stamps)
    through the AHRS's lag (:meth:`SensorSpecs.ahrs_turn_sigma`); being correlated over the lag's
    time constant, it enters as its white-noise equivalent at the AHRS rate
    (:func:`pipeline.sensors.white_equivalent`).
    """
    t = tel.ahrs.time
    load = np.interp(t, t_u, np.linalg.norm(u[:, :3], axis=1)) / G0
    turn = white_equivalent(specs.ahrs_turn_sigma(t, load), specs.ahrs_time_constant, _rate(t))
    return specs.ahrs_cov()[None] + (turn**2)[:, None, None] * np.eye(3)


# ---- runs ----------------------------------------------------------------------------------------------------


def _streams(problem: Problem, camera: bool, bearings: bool = False) -> list:
    out = list(problem.streams)
    if camera and problem.camera is not None:
        out.append(problem.camera)
    if bearings and problem.bearings is not None:
        out.append(problem.bearings)
    return out


def _config(problem: Problem):
    from estimation.filters import FilterConfig

    return FilterConfig(**problem.config)


def forward(problem: Problem, filter_name: str, camera: bool = False, bearings: bool = False):
    """One filter's forward run over the problem (``camera``: with the camera fixes, ``bearings``: the pylon
    bearings)."""
    from estimation.filters import run_filter

    return run_filter(problem.t_u, problem.u, _streams(problem, camera, bearings), problem.x0, problem.P0,
                      Q1=problem.Q1, variant=filter_name, config=_config(problem))


def _smoothed(problem: Problem, filter_name: str, camera: bool, forward, bearings: bool = False):
    """Two-filter smoother over the forward run (estimation.smoother), written over the forward's covariance
    buffer (``consume_forward``: the forward run's Estimates must be made before)."""
    from estimation import smoother

    return smoother.smooth(filter_name, problem.t_u, problem.u, _streams(problem, camera, bearings), problem.x0,
                           problem.P0, Q1=problem.Q1, forward=forward, consume_forward=True,
                           config=_config(problem))


def _job(args):
    """One unit of work for the pool: a filter's forward run and, if wanted, its smoother, returned as the
    Estimates of ``wanted`` (the variants on this run), or a GTSAM failure message (Smoother 4).

    Converted here, in the worker: a run's full per-step covariances (K x n x n: 150 MB for an 18-minute log at
    18 states) are dropped with the run instead of crossing the process boundary and staying alive until every
    run has finished (measured: 1.36 GB peak for Filter 3 + Smoother 3 + Smoother 4 of an 18-minute flight).
    """
    problem, filter_name, camera, wanted, bearings = args
    t0 = _time.perf_counter()
    if filter_name == graph_variant.GRAPH:  # Smoother 4: no forward filter
        try:
            res = graph_variant.run_graph(problem, camera)
        except RuntimeError as exc:  # GTSAM: an indeterminate (ill-conditioned) system; the other variants go on
            return str(exc).strip().splitlines()[0]
        t = _time.perf_counter() - t0
        return {v.key: _add_baro_consider(problem, graph_variant.to_estimate(v, res, t)) for v in wanted}
    fwd = forward(problem, filter_name, camera, bearings)
    t1 = _time.perf_counter()
    out = {v.key: _add_baro_consider(problem, _to_estimate(v, fwd, t1 - t0)) for v in wanted if not v.smoothed}
    if any(v.smoothed for v in wanted):  # over fwd.P: the filter's Estimates above hold copies of what they need
        smo = _smoothed(problem, filter_name, camera, fwd, bearings)
        t2 = _time.perf_counter()
        out.update({v.key: _add_baro_consider(problem, _to_estimate(v, smo, t2 - t0)) for v in wanted if v.smoothed})
    return {v.key: out[v.key] for v in wanted}


def _rejections(innovations) -> tuple[dict[str, int], dict[str, np.ndarray]]:
    counts, times = {}, {}
    for name, rec in (innovations or {}).items():
        counts[name] = rec.n_rejected
        times[name] = rec.time[~rec.accepted]
    return counts, times


def _to_estimate(variant: Variant, res, runtime: float) -> Estimate:
    smoothed = getattr(res, "forward", None) is not None  # a SmootherResult: its runs' signals
    own = res.forward.innovations if smoothed else res.innovations
    innovations = {}
    for name, rec in ({} if smoothed else own).items():
        if len(rec.time):
            innovations[name] = Innovations(rec.time, rec.nu, rec.S, rec.accepted)
    rejected, rejected_time = _rejections(own)
    back = getattr(res, "backward", None)
    rejected_backward = _rejections(back.innovations)[0] if back is not None else None
    s_k = None
    if getattr(res, "s_k", None) is not None and len(res.s_k):
        s_k = Signal(res.s_k_time, res.s_k)
    prob = getattr(res, "model_prob", None)
    keep = getattr(res, "fusion_keep", None)
    P = np.asarray(res.P)
    P_wind = P[:, model.WIND, model.WIND].copy() if model.has_wind(res.x) else None
    x = exported_states(np.asarray(res.x))
    return Estimate(variant=variant, time=np.asarray(res.time), x=x,
                    P_pos=P[:, model.POS, model.POS].copy(), innovations=innovations, s_k=s_k,
                    model_prob=None if prob is None else np.asarray(prob), runtime_s=runtime, rejected=rejected,
                    rejected_backward=rejected_backward, rejected_time=rejected_time, P_wind=P_wind,
                    fusion_unfused=None if keep is None else int(np.count_nonzero(~keep.all(axis=1))))


def exported_states(x: np.ndarray) -> np.ndarray:
    """A run's states (K, n) as an estimate carries them: the 16 or 18, u v w the best estimate of the body-axis
    ground velocity, which with the velocity-error states (21) is V + R^T dv (estimation.velocity_error: the
    IMU-integrated V errs by -dv); the velocity-error states themselves stay inside the filters."""
    out = np.array(x[:, : model.N_STATE_WIND], dtype=float)
    if model.has_velocity_error(x):
        R = model.rotation_body_to_ned(x[:, model.QUAT])
        out[:, model.VEL] += np.einsum("kji,kj->ki", R, x[:, model.VERR])
    return out


def run_variants(problem: Problem, variants: Sequence[Variant] = VARIANTS, jobs: int = 1,
                 progress: Callable[[str], None] | None = None) -> dict[str, Estimate]:
    """Run the requested variants; returns ``{variant.key: Estimate}`` in the order of ``variants``.

    "+ G" variants need camera fixes, "+ B" variants pylon bearings: without any they raise RacepathError.
    """
    variants = list(variants)
    if not any(s.name == "ahrs" for s in problem.streams):  # Smoother 4's attitude factors are the AHRS's
        for v in [v for v in variants if v.filter == graph_variant.GRAPH]:
            stage(f"{v.label} needs an AHRS and is left out (the log has none)")
        variants = [v for v in variants if v.filter != graph_variant.GRAPH]
        if not variants:
            return {}
    if any(v.camera for v in variants) and problem.camera is None:
        raise RacepathError("the '+ G' variants need camera fixes, and the vision stage found none")
    if any(v.bearings for v in variants) and problem.bearings is None:
        raise RacepathError("the '+ B' variants need pylon bearings, and the vision stage measured none")
    work = {}
    for v in variants:
        work.setdefault((v.filter, v.camera, v.bearings), []).append(v)
    tasks = [(problem, f, cam, wanted, brg) for (f, cam, brg), wanted in work.items()]
    results = {}
    if jobs > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(_job, t): (t[1], t[2], t[4]) for t in tasks}
            for fut, key in futures.items():
                results[key] = fut.result()
                if progress:
                    progress(f"{key[0]}{' + B' if key[2] else ''}{' + G' if key[1] else ''}")
    else:
        for t in tasks:
            results[(t[1], t[2], t[4])] = _job(t)
            if progress:
                progress(f"{t[1]}{' + B' if t[4] else ''}{' + G' if t[2] else ''}")
    out = {}
    for v in variants:
        res = results[(v.filter, v.camera, v.bearings)]
        if isinstance(res, str):
            stage(f"{v.label} failed and is left out: GTSAM: {res}")
            continue
        out[v.key] = res[v.key]
    if not out:
        raise RacepathError("no variant could be estimated (see the messages above)")
    return out
