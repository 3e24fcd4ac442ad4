"""The true flight path of a simulated race: a quintic spline through designed waypoints.

The course is designed as a chain of pieces whose curvature is continuous:

* at every gate its centre at the gate's altitude, reached along the gate's
  flight direction with zero curvature, so the airplane crosses the gate line
  square and between the pylons;
* between ordinary gates a quintic Hermite curve (tangents along the gate
  directions, zero second derivative at both ends): the slalom;
* after a ``high_g_turn`` gate a 180 deg reversal made of two 90 deg turns whose
  curvature rises and falls as sin^2 (peak acceleration ``turn_load``) joined by
  a straight, solved in closed form to end on the next gate's centre;
* after a ``vertical_turn`` gate a pull-up to ``climb_angle``, a 180 deg turn in a
  plane tilted from the vertical, a dive and a pull-out, solved in closed form
  (tilt, straights) to end on the next gate's centre.

The waypoints (every ~10 m along the designed pieces) are timed by a smoothed
speed profile and interpolated by a quintic spline in time
(``scipy.interpolate.make_interp_spline``, k = 5): position, velocity,
acceleration and jerk are continuous, and evaluable at any instant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import BSpline, make_interp_spline
from scipy.ndimage import gaussian_filter1d
from scipy.optimize import brentq

from estimation.constants import GRAVITY as G0
from pipeline.errors import RacepathError
from pipeline.io.track import Track
from pipeline.sim.scenario import TrajectoryConfig

UP = np.array([0.0, 0.0, -1.0])  # NED
MARGIN = 30.0  # m of straight flight between a gate and a maneuver
SPACING = 10.0  # m between the waypoints along designed maneuvers
SPEED_SMOOTHING = 120.0  # m, Gaussian sigma of the speed profile along the path


@dataclass(frozen=True)
class Trajectory:
    """Position spline in time plus the design data needed to score it."""

    spline: BSpline  # t -> NED position (3,)
    t_start: float
    t_end: float
    passage_guess: tuple  # ((lap, gate_id, t_design, down_design), ...) in race order
    waypoints: np.ndarray  # (n, 3) design waypoints
    waypoint_times: np.ndarray  # (n,)

    def position(self, t) -> np.ndarray:
        return self.spline(t)

    def velocity(self, t) -> np.ndarray:
        return self.spline(t, 1)

    def acceleration(self, t) -> np.ndarray:
        return self.spline(t, 2)


def _shape(s: np.ndarray, length: float, ramp: float, dip: float) -> np.ndarray:
    """Curvature profile / kappa_max, smooth (C1) in s.

    Without a dip: sin^2 ramps over the first and last ``ramp`` fraction and a
    plateau.  With a dip (a 180 deg turn): ramp in, plateau, ease down to
    (1 - dip) over the middle third, ease up, plateau, ramp out.
    """
    if dip > 0.0:
        hold, ease = 0.08, 0.1  # fractions of the length at full curvature, and easing into the dip
        knots = np.array(
            [0.0, ramp, ramp + hold, ramp + hold + ease, 1.0 - ramp - hold - ease, 1.0 - ramp - hold, 1.0 - ramp, 1.0]
        )
        values = np.array([0.0, 1.0, 1.0, 1.0 - dip, 1.0 - dip, 1.0, 1.0, 0.0])
    else:
        knots, values = np.array([0.0, ramp, 1.0 - ramp, 1.0]), np.array([0.0, 1.0, 1.0, 0.0])
    x = np.clip(s / length, 0.0, 1.0)
    i = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2)
    frac = (x - knots[i]) / np.maximum(knots[i + 1] - knots[i], 1e-12)
    return values[i] + (values[i + 1] - values[i]) * np.sin(0.5 * np.pi * frac) ** 2


def _bump(angle: float, length: float, ramp: float = 0.5, dip: float = 0.0):
    """Turn by ``angle`` over arc length ``length`` with the smooth curvature profile ``_shape``.

    Zero curvature and zero curvature rate at both ends.  Returns s, forward f(s)
    and sideways l(s) in the frame of the initial tangent.
    """
    n = max(int(length / 0.25), 400)
    s = np.linspace(0.0, length, n + 1)
    shape = _shape(s, length, ramp, dip)
    theta = cumulative_trapezoid(shape, s, initial=0.0)
    theta *= angle / theta[-1]
    f = cumulative_trapezoid(np.cos(theta), s, initial=0.0)
    lat = cumulative_trapezoid(np.sin(theta), s, initial=0.0)
    return s, f, lat


def _peak_curvature_length(angle: float, kappa_max: float, ramp: float) -> float:
    """Length of a ``_bump`` of the given angle whose plateau curvature is kappa_max."""
    return angle / (kappa_max * (1.0 - ramp))  # the two sin^2 ramps average to one half


class _Turtle:
    """Builds a path from straights and sin^2 turns; records dense points and speeds."""

    def __init__(self, start: np.ndarray, tangent: np.ndarray):
        self.pos = np.asarray(start, float)
        self.tangent = np.asarray(tangent, float) / np.linalg.norm(tangent)
        self.points: list[np.ndarray] = []

    def straight(self, length: float) -> None:
        if length < 0.5 * SPACING:  # too short for a waypoint of its own: the neighbours carry it
            self.pos = self.pos + length * self.tangent
            return
        s = np.linspace(0.0, length, max(int(np.ceil(length / SPACING)), 1) + 1)[1:]
        self.points.append(self.pos + s[:, None] * self.tangent)
        self.pos = self.pos + length * self.tangent

    def turn(self, angle: float, length: float, normal: np.ndarray, ramp: float, dip: float = 0.0) -> None:
        """Turn the tangent by ``angle`` towards ``normal`` (unit, perpendicular to it)."""
        normal = np.asarray(normal, float)
        s, f, lat = _bump(angle, length, ramp, dip)
        pts = self.pos + f[:, None] * self.tangent + lat[:, None] * normal
        idx = np.linspace(0, len(s) - 1, max(int(np.ceil(length / SPACING)), 1) + 1).round().astype(int)[1:]
        self.points.append(pts[idx])
        self.pos = pts[-1]
        self.tangent = np.cos(angle) * self.tangent + np.sin(angle) * normal

    def path(self) -> np.ndarray:
        return np.concatenate(self.points) if self.points else np.zeros((0, 3))


def _horizontal(v: np.ndarray) -> np.ndarray:
    v = np.array([v[0], v[1], 0.0])
    return v / np.linalg.norm(v)


def _right_of(d: np.ndarray) -> np.ndarray:
    """Horizontal unit vector to the right of the horizontal direction d (NED)."""
    return np.array([-d[1], d[0], 0.0])


TURN_RAMP = 0.15  # fraction of a 180 deg high-g turn spent rolling in (and out): ~1 s
QUARTER_RAMP = 0.45  # the same for each of two quarter turns (a shorter turn: a longer fraction)
PULL_RAMP = 0.35  # pull-up / pull-out of the vertical turn
TOP_RAMP = 0.2  # the 180 deg turn at the top of the vertical turn


def high_g_turn(p_a, d_a, p_b, cfg: TrajectoryConfig) -> np.ndarray:
    """Points of a 180 deg reversal from p_a (heading d_a) to p_b (heading -d_a)."""
    d_a = _horizontal(d_a)
    rel = p_b - p_a
    lateral = float(rel @ _right_of(d_a))
    side = _right_of(d_a) * np.sign(lateral or 1.0)
    w = abs(lateral)
    along = float(rel @ d_a)
    kappa = np.sqrt(max((cfg.turn_load * G0) ** 2 - G0**2, 1.0)) / cfg.turn_speed**2
    turtle = _Turtle(p_a, d_a)
    # one 180 deg turn whose curvature dips in the middle just enough to span w at kappa_max:
    # lateral * kappa_max = pi * g_hat(dip) / mean_shape(dip), independent of the length
    def span(dip):
        s = np.linspace(0.0, 1.0, 4001)
        _, _, lat = _bump(np.pi, 1.0, TURN_RAMP, dip)
        return np.pi * lat[-1] / np.mean(_shape(s, 1.0, TURN_RAMP, dip))

    need = w * kappa
    if need <= span(0.9):
        dip = 0.0 if need <= span(0.0) else brentq(lambda d: span(d) - need, 0.0, 0.9, xtol=1e-6)
        _, _, lat = _bump(np.pi, 1.0, TURN_RAMP, dip)
        length = w / lat[-1]  # too narrow for the design load even without a dip: tighter turn
        d1 = MARGIN + max(0.0, along)
        turtle.straight(d1)
        turtle.turn(np.pi, length, side, TURN_RAMP, dip)
        turtle.straight(d1 - along)
        return _close(turtle, p_a, p_b)
    # wider than one turn can span at the design load: two quarter turns and a straight
    length = _peak_curvature_length(np.pi / 2, kappa, QUARTER_RAMP)
    _, f, lat = _bump(np.pi / 2, length, QUARTER_RAMP)
    straight = w - f[-1] - lat[-1]
    # forward balance: d1 + f - lat - d2 = along
    d1 = MARGIN + max(0.0, along - (f[-1] - lat[-1]))
    d2 = d1 + f[-1] - lat[-1] - along
    turtle.straight(d1)
    turtle.turn(np.pi / 2, length, side, QUARTER_RAMP)
    turtle.straight(straight)
    turtle.turn(np.pi / 2, length, -d_a, QUARTER_RAMP)
    turtle.straight(d2)
    return _close(turtle, p_a, p_b)


def vertical_turn(p_a, d_a, p_b, cfg: TrajectoryConfig) -> np.ndarray:
    """Points of a vertical turning maneuver from p_a (heading d_a) to p_b (heading -d_a).

    Pull-up to the climb angle gamma, a straight climb l1, a 180 deg turn in the
    plane (t1, n_top) tilted by phi from the vertical, a straight dive l2 and a
    pull-out.  The pull-up and pull-out displacements cancel, so the closure
    p_b - p_a = (d1 - d2) d_a + (l1 - l2) t1 + y u_p + x right is linear in
    (d1 - d2, l1 - l2, y = D sin.. ) and solved with d1 = d2 when the tilt allows.
    """
    d_a = _horizontal(d_a)
    gamma = np.radians(cfg.climb_angle)
    u_p = -np.sin(gamma) * d_a + np.cos(gamma) * UP  # "up" perpendicular to the climb
    right = _right_of(d_a)
    pull_length = _peak_curvature_length(gamma, cfg.pull_load * G0 / cfg.speed**2, PULL_RAMP)
    rel = p_b - p_a
    b_u, b_a = float(rel @ UP), float(rel @ d_a)
    x_lat = float(rel @ right)  # = diameter * sin(phi)
    y_up = b_u * np.cos(gamma) - b_a * np.sin(gamma)  # = diameter * cos(phi), with d1 = d2
    y_min = abs(x_lat) * np.tan(np.radians(10.0)) + 20.0  # keep the top turn at least 10 deg from flat
    y_up = max(y_up, y_min)
    # along d_a: asym + dL cos(g) - y sin(g) = b_a ; up: dL sin(g) + y cos(g) = b_u
    d_l = (b_u - y_up * np.cos(gamma)) / np.sin(gamma)
    asym = b_a - d_l * np.cos(gamma) + y_up * np.sin(gamma)  # d1 - d2
    _, _, g_top = _bump(np.pi, 1.0, TOP_RAMP)
    s_top = np.hypot(x_lat, y_up) / g_top[-1]
    phi = np.arctan2(x_lat, y_up)
    n_top = np.cos(phi) * u_p + np.sin(phi) * right
    l_min = 20.0
    l1, l2 = (l_min + d_l, l_min) if d_l >= 0 else (l_min, l_min - d_l)
    d1, d2 = (MARGIN + asym, MARGIN) if asym >= 0 else (MARGIN, MARGIN - asym)
    turtle = _Turtle(p_a, d_a)
    turtle.straight(d1)
    turtle.turn(gamma, pull_length, UP, PULL_RAMP)
    turtle.straight(l1)
    turtle.turn(np.pi, s_top, n_top, TOP_RAMP)
    turtle.straight(l2)
    turtle.turn(gamma, pull_length, u_p, PULL_RAMP)
    turtle.straight(d2)
    return _close(turtle, p_a, p_b)


def _hermite_basis(degree: int) -> np.ndarray:
    """Coefficients (4, degree + 1) of the Hermite basis [p0, p1, m0, m1] of odd ``degree``:
    value and first derivative given at u = 0 and 1, derivatives 2..(degree - 1) / 2 zero."""
    n = degree + 1
    rows = []
    for u in (0.0, 1.0):
        for d in range((degree + 1) // 2):
            rows.append([np.prod(range(k - d + 1, k + 1)) * u ** (k - d) if k >= d else 0.0 for k in range(n)])
    a = np.array(rows)  # rows: (u0, d0), (u0, d1), ..., (u1, d0), (u1, d1), ...
    half = n // 2
    rhs = np.zeros((n, 4))
    rhs[0, 0] = rhs[half, 1] = rhs[1, 2] = rhs[half + 1, 3] = 1.0
    return np.linalg.solve(a, rhs).T


CONNECTOR_BASIS = _hermite_basis(7)  # zero curvature and zero curvature rate at both gates


def connector(p_a, d_a, p_b, d_b) -> np.ndarray:
    """Points of an ordinary gate-to-gate leg: a degree-7 Hermite curve from p_a (tangent d_a)
    to p_b (tangent d_b) with zero second and third derivatives at both ends (curvature and
    roll rate continuous with the straight gate crossings), resampled every ~SPACING m."""
    chord = float(np.linalg.norm(p_b - p_a))
    u = np.linspace(0.0, 1.0, 2001)
    h = np.polynomial.polynomial.polyval(u, CONNECTOR_BASIS.T)  # (4, n)
    ends = np.stack([p_a, p_b, chord * np.asarray(d_a), chord * np.asarray(d_b)])
    curve = h.T @ ends
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    n = max(int(np.ceil(s[-1] / SPACING)), 2)
    targets = np.linspace(0.0, s[-1], n + 1)[1:-1]
    return np.column_stack([np.interp(targets, s, curve[:, i]) for i in range(3)])


def _close(turtle: _Turtle, p_a, p_b) -> np.ndarray:
    """The maneuver's points; its end must land on p_b (closure of the closed-form solve).

    The remaining altitude difference of a level maneuver (and the millimetres of
    quadrature error) is spread along it by a smooth step.
    """
    pts = turtle.path()
    miss = p_b - turtle.pos
    if np.linalg.norm(miss[:2]) > 0.1:  # the closed-form solve is exact up to the quadrature
        raise RacepathError(f"internal: maneuver misses its end point by {np.linalg.norm(miss):.3g} m")
    u = np.linspace(0.0, 1.0, len(pts) + 1)[1:]
    pts = pts + (u**3 * (10.0 - 15.0 * u + 6.0 * u**2))[:, None] * miss  # smooth step: no kink at either end
    return pts[:-1]  # p_b itself is the next gate's centre


def _aim_point(track: Track, gid: str, altitude: float, offset: float) -> np.ndarray:
    """Where the pilot aims in a gate: ``offset`` m along the gate line from its centre, at ``altitude``."""
    gate = track.gate(gid)
    along = (gate.line[1] - gate.line[0]) / gate.width
    return np.array([*(gate.centre[:2] + offset * along), -altitude])


def design_waypoints(track: Track, cfg: TrajectoryConfig, laps: int, rng: np.random.Generator):
    """Waypoints (n, 3), design speeds (n,), and the index of each gate centre in race order."""
    seq = [(lap, gid) for lap in range(1, laps + 1) for gid in track.order]
    alt = cfg.gate_altitude + rng.uniform(-cfg.gate_altitude_spread, cfg.gate_altitude_spread, len(seq))
    offset = rng.uniform(-cfg.gate_offset, cfg.gate_offset, len(seq))
    points, speeds, gate_idx = [], [], []

    def add(pts, speed):
        pts = np.atleast_2d(pts)
        points.append(pts)
        speeds.append(np.broadcast_to(np.asarray(speed, float), (len(pts),)).copy())

    for k, (_lap, gid) in enumerate(seq):
        gate = track.gate(gid)
        d = np.array([*track.normal(gid), 0.0])
        centre = _aim_point(track, gid, alt[k], offset[k])
        if k == 0:
            start = centre - cfg.lead_in * cfg.speed * d
            add(np.linspace(start, centre, int(cfg.lead_in * cfg.speed / (3 * SPACING)) + 2)[:-1], cfg.speed)
        gate_idx.append(sum(len(p) for p in points))
        add([centre], cfg.speed)
        exit_point = centre
        if k + 1 < len(seq):
            d_next = np.array([*track.normal(seq[k + 1][1]), 0.0])
            approach = _aim_point(track, seq[k + 1][1], alt[k + 1], offset[k + 1])
            if gate.maneuver_after == "high_g_turn":
                add(high_g_turn(exit_point, d, approach, cfg), cfg.turn_speed)
            elif gate.maneuver_after == "vertical_turn":
                pts = vertical_turn(exit_point, d, approach, cfg)
                climb = np.maximum(-pts[:, 2] - alt[k], 0.0)
                v2 = cfg.speed**2 - 2.0 * cfg.climb_energy * G0 * climb
                add(pts, np.sqrt(np.maximum(v2, 70.5**2)))
            else:
                add(connector(exit_point, d, approach, d_next), cfg.speed)
        else:
            end = exit_point + cfg.lead_out * cfg.speed * d
            add(np.linspace(exit_point, end, 6)[1:], cfg.speed)
    return np.concatenate(points), np.concatenate(speeds), gate_idx, seq, alt


def _timing(points: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    """Waypoint times from a speed profile smoothed along the path (Gaussian in distance)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    grid = np.arange(0.0, s[-1] + 1.0, 1.0)
    v = np.interp(grid, s, speeds)
    v = gaussian_filter1d(v, SPEED_SMOOTHING, mode="nearest")
    t_grid = cumulative_trapezoid(1.0 / v, grid, initial=0.0)
    return np.interp(s, grid, t_grid)


def build_trajectory(track: Track, cfg: TrajectoryConfig, laps: int, rng: np.random.Generator) -> Trajectory:
    """Design the race's waypoints and fit the quintic position spline through them."""
    points, speeds, gate_idx, seq, alt = design_waypoints(track, cfg, laps, rng)
    times = _timing(points, speeds)
    v0 = (points[1] - points[0]) / (times[1] - times[0])
    v1 = (points[-1] - points[-2]) / (times[-1] - times[-2])
    zero = np.zeros(3)
    spline = make_interp_spline(times, points, k=5, bc_type=([(1, v0), (2, zero)], [(1, v1), (2, zero)]))
    guess = tuple(
        (lap, gid, float(times[i]), float(-alt[k])) for k, ((lap, gid), i) in enumerate(zip(seq, gate_idx, strict=True))
    )
    return Trajectory(spline, float(times[0]), float(times[-1]), guess, points, times)
