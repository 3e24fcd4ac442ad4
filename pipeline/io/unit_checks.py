"""Unit and axis mistakes found by one sensor against another (docs/telemetry.md, "Cross-checks").

The range checks of :mod:`pipeline.io.telemetry` miss a unit whose values stay in range: rates
in deg/s of a gentle flight (30 deg/s < 34.9), an airspeed in kt (85 m/s = 165 kt < 200), a
baro in ft, a baro above sea level.  Two sensors that see the same motion tell them apart:

- gyro against AHRS: the rotation between AHRS samples ``ROT_STEP`` apart against the gyro
  rates integrated over it, per body axis; the least-squares slope is 1 in the right units,
  1/57.3 for deg/s read as rad/s, -1 for an axis of the other sign (FLU for FRD).  Decided
  at the geometric middle (57.3^0.5 = 7.6), tested only on an axis that turns: rms AHRS
  increment > ``ROT_MIN`` (10x the 1 deg AHRS noise of a 0.2 s increment, ~1.4 deg).
- airspeed against GPS: k x TAS = |V_ground - wind| with a constant wind, fitted for (k, w_N, w_E)
  to the GPS ground velocity over ``SPEED_STEP`` (1 s: 2.8 m/s noise from a 2 m GPS; the vertical
  speed from the baro), Cauchy loss at 3 m/s (gusts, and GPS faults: a fault can hold a fifth of the
  pairs, where a convex loss's linear tail still pulls the scale - a receiver frozen for 8 s of 38 s gave
  Huber 4.2); pairs with no displacement at all (a repeated fix) or faster than sound (340 m/s: an
  outlier or the jump at a frozen fix's end, not a propeller airplane) are not velocities and are left
  out; k is 1 in m/s, 0.514 for kt read as m/s, 0.278 for km/h.
  Decided at sqrt(1 x 1.944) = 1.39 (pitot calibration errors are a few %), only when the
  courses flown spread (mean resultant length of the course unit vectors < 0.5: turns seen, the
  wind and k separable).
- baro against GNSS height (a log with ``gps_alt``): the slope of baro on GNSS height is 1 in
  metres, 3.28 for ft (decided at sqrt(3.28) = 1.81), tested when the height varies by
  > sqrt(10) x 5 m (GNSS vertical noise: the slope's dilution by it is then < 10 %) and the two
  correlate (> 0.9: a jammed receiver's heights say nothing of the unit); their
  median difference stays within ``DATUM_LIMIT`` (150 m: the geoid undulation, -107..+86 m,
  when a receiver's height is above sea level, plus a few hPa of altimeter setting), beyond it
  the baro is above sea level (or another datum), not above the origin.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from pipeline.errors import RacepathError

ROT_STEP = 0.2  # s between the AHRS samples compared (AHRS noise ~1 deg against a 0.2 s turn)
ROT_MIN = np.radians(1.4)  # rad: rms AHRS increment over ROT_STEP below which an axis is not tested
RATE_RATIO = np.sqrt(180.0 / np.pi)  # 7.6: middle of rad/s (1) and deg/s (57.3) on a log scale
SPEED_STEP = 1.0  # s between the GPS fixes of a ground velocity
SPEED_RATIO = np.sqrt(3600.0 / 1852.0)  # 1.39: middle of m/s (1) and kt (1.944)
SPEED_OF_SOUND = 340.0  # m/s: a GPS ground speed above it is a fault, not a propeller airplane
COURSE_SPREAD = 0.5  # mean resultant length of the course unit vectors below which the wind fit is tested
ALT_RATIO = np.sqrt(1.0 / 0.3048)  # 1.81: middle of m (1) and ft (3.28)
ALT_SPREAD_MIN = np.sqrt(10.0) * 5.0  # m of GNSS-height std before the baro/GNSS slope is tested
ALT_CORRELATION = 0.9  # the slope is tested only where baro and GNSS height move together (no jammed heights)
DATUM_LIMIT = 150.0  # m of median baro - GNSS height above the origin


def _pairs(t: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) with t[j] the first stamp >= t[i] + step (i with such a j)."""
    j = np.searchsorted(t, t + step)
    i = np.flatnonzero(j < len(t))
    return i, j[i]


def check_gyro(src: str, imu_t, gyro, ahrs_t, euler) -> None:
    """Gyro rates against the AHRS rotation, per axis (module docstring)."""
    i, j = _pairs(ahrs_t, ROT_STEP)
    i, j = i[(ahrs_t[j] - ahrs_t[i]) < 2.0 * ROT_STEP], j[(ahrs_t[j] - ahrs_t[i]) < 2.0 * ROT_STEP]  # no gaps
    if len(i) < 10:
        return
    R = Rotation.from_euler("ZYX", euler[:, ::-1])
    seen = (R[i].inv() * R[j]).as_rotvec()  # body-frame rotation from sample i to j
    # the gyro integrated over [t_i, t_j] (trapezoid on a cumulative integral, interpolated at the ends)
    cum = np.vstack([np.zeros(3), np.cumsum(0.5 * (gyro[1:] + gyro[:-1]) * np.diff(imu_t)[:, None], axis=0)])
    at = np.column_stack([np.interp(ahrs_t, imu_t, cum[:, k]) for k in range(3)])
    inside = (ahrs_t[i] >= imu_t[0]) & (ahrs_t[j] <= imu_t[-1])
    seen, gyro_rot = seen[inside], (at[j] - at[i])[inside]
    for k, name in enumerate(("p", "q", "r")):
        if len(seen) < 10 or np.sqrt(np.mean(seen[:, k] ** 2)) < ROT_MIN:
            continue
        slope = float(np.sum(seen[:, k] * gyro_rot[:, k]) / max(np.sum(gyro_rot[:, k] ** 2), 1e-30))
        if slope < 0:
            raise RacepathError(
                f"{src}: column '{name}' turns the other way from the AHRS attitude (slope {slope:.2f}): a body "
                f"axis of the other sign (FLU logger? column map: scale: -1 on ay, az, q, r)"
            )
        if not 1.0 / RATE_RATIO <= slope <= RATE_RATIO:
            hint = ("looks like deg/s where rad/s are expected (column map: unit: deg/s)" if slope < 1
                    else "the gyro turns far less than the AHRS: rad/s declared as deg/s, or the AHRS in other units?")
            raise RacepathError(
                f"{src}: column '{name}': the AHRS turns {slope:.3g} x the integrated gyro rate (1 expected, "
                f"decided at [{1 / RATE_RATIO:.2f}, {RATE_RATIO:.2f}]): {hint}"
            )


def check_airspeed(src: str, tas_t, tas, gps_t, ne, baro_t=None, baro=None) -> None:
    """Airspeed scale from a constant-wind fit against the GPS ground velocity (module docstring)."""
    i, j = _pairs(gps_t, SPEED_STEP)
    keep = (gps_t[j] - gps_t[i]) < 2.0 * SPEED_STEP
    i, j = i[keep], j[keep]
    if len(i) < 10:
        return
    dt = gps_t[j] - gps_t[i]
    mid = 0.5 * (gps_t[i] + gps_t[j])
    v = (ne[j] - ne[i]) / dt[:, None]
    speed = np.linalg.norm(v, axis=1)
    real = (speed > 0.0) & (speed < SPEED_OF_SOUND)  # a repeated fix, an outlier's jump: no velocity
    if real.sum() < 10:
        return
    dt, mid, v, i, j = dt[real], mid[real], v[real], i[real], j[real]
    course = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)
    if np.linalg.norm(course.mean(axis=0)) >= COURSE_SPREAD:
        return  # one course flown: wind and scale are not separable
    vd2 = 0.0
    if baro is not None and len(baro_t) > 1:
        vd2 = ((np.interp(gps_t[j], baro_t, baro) - np.interp(gps_t[i], baro_t, baro)) / dt) ** 2
    a = np.interp(mid, tas_t, tas)
    inside = (mid >= tas_t[0]) & (mid <= tas_t[-1]) & (a > 0)
    if inside.sum() < 10:
        return
    a, v, vd2 = a[inside], v[inside], (vd2[inside] if np.ndim(vd2) else vd2)
    # k a = |(v - w, vd)|: the airspeed is the ground velocity less a constant horizontal wind (Cauchy loss: gusts
    # and GPS faults are outliers). The linear form in (k^2, w, |w|^2) is ill-conditioned when the speed varies
    # little (k^2 a^2 nearly constant, collinear with |w|^2), hence the three-parameter nonlinear fit.
    fit = least_squares(lambda p: p[0] * a - np.sqrt(np.sum((v - p[1:3]) ** 2, axis=1) + vd2),
                        [1.0, 0.0, 0.0], loss="cauchy", f_scale=3.0)
    if not fit.success or fit.x[0] <= 0:
        return
    k = float(fit.x[0])
    if not 1.0 / SPEED_RATIO <= k <= SPEED_RATIO:
        unit = min((("kt", 1852 / 3600), ("km/h", 1 / 3.6), ("mph", 0.44704), ("m/s", 1.0)),
                   key=lambda u: abs(np.log(k / u[1])))[0]
        raise RacepathError(
            f"{src}: column 'tas': the GPS ground speed with a constant wind fits an airspeed of {k:.3g} x the "
            f"logged one (1 expected, decided at [{1 / SPEED_RATIO:.2f}, {SPEED_RATIO:.2f}]): looks like {unit} "
            f"(column map: tas: {{column: ..., unit: {unit}}})"
        )


def check_baro(src: str, baro_t, baro, gps_t, height) -> None:
    """Baro against the GNSS height above the origin: unit (slope) and datum (median difference)."""
    ok = np.isfinite(height) & (gps_t >= baro_t[0]) & (gps_t <= baro_t[-1])
    if ok.sum() < 10:
        return
    h, b = height[ok], np.interp(gps_t[ok], baro_t, baro)
    if np.std(h) > ALT_SPREAD_MIN and np.corrcoef(b, h)[0, 1] > ALT_CORRELATION:
        slope = float(np.cov(b, h)[0, 1] / np.var(h, ddof=1))
        if not 1.0 / ALT_RATIO <= slope <= ALT_RATIO:
            hint = "looks like ft (column map: unit: ft)" if slope > 1 else "the GNSS height in ft, or the baro?"
            raise RacepathError(
                f"{src}: column 'baro_alt' changes {slope:.3g} x the GNSS height (1 expected, decided at "
                f"[{1 / ALT_RATIO:.2f}, {ALT_RATIO:.2f}]): {hint}"
            )
    diff = float(np.median(b - h))
    if abs(diff) > DATUM_LIMIT:
        raise RacepathError(
            f"{src}: column 'baro_alt' lies {diff:+.0f} m from the GNSS height above the origin (median; limit "
            f"{DATUM_LIMIT:g} m): the contract's baro is above the origin's altitude, not above sea level or "
            f"another datum (column map: baro_alt: {{column: ..., offset: {-diff:.0f}}}); or gps_alt is not the "
            f"height above the ellipsoid of the origin"
        )
