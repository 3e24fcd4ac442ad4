"""Measurement streams: each carries its stamps, values, covariances and its model of eq. (9).

The idea is navlie's / pyins': a measurement knows its own function h, so the filter
only has to "propagate to the stamp, then correct" with whatever samples share that
instant.  Builders turn plain sensor arrays into streams:

=========  ==========================  =========================================
name       values                      h (estimation.model)
=========  ==========================  =========================================
``ahrs``   unit quaternion e_m (4)     ``h_quaternion``; Euler -> quaternion and
                                       its covariance by the unscented transform
                                       (Terra et al. 2014), q/-q resolved against
                                       the prediction when assimilated
``tas``    true airspeed (1)           ``h_tas``; R inflated for unmodelled wind
``baro``   altitude H = -z_E (1)       ``h_baro``
``gps``    north, east (2)             ``h_gps``
``camera`` north, east of a gate (2)   ``h_camera``, per-fix 2x2 covariance
``bearing`` 0 (4): chart of the rays   ``estimation.bearing.MODEL(x, params)``,
           to a pylon's base and top   per-sample parameters (pylon, measured rays)
=========  ==========================  =========================================

Every h above is a declared :class:`estimation.measurement_models.MeasurementModel` (a linear
selection of states, or the named nonlinear TAS / bearing), which both backends read.  A stream may
carry any other vectorised callable ``h(x)``: the numpy backend runs it, the compiled backend refuses
it with an error naming the stream (:func:`estimation.fastukf.plan`).

A sample whose value or covariance is not finite is skipped by the filter and
counted (``FilterResult.n_skipped``); wrong shapes raise ValueError here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from estimation import attitude, model
from estimation.measurement_models import MeasurementModel
from estimation.ukf import CUBATURE, SigmaRule, sigma_points_from_sqrt

# rms along-track component of a 5 m/s horizontal wind seen from a random heading: 5/sqrt(2)
DEFAULT_WIND_SIGMA = 3.5  # m/s


@dataclass(frozen=True, eq=False)
class MeasurementStream:
    """One sensor: ``times (n,)``, ``values (n, m)``, ``R (n, m, m)`` and ``h: x (..., 16) -> (..., m)``
    (a declared MeasurementModel, module docstring).

    ``quaternion=True`` marks a stream whose values are quaternions (sign resolved
    against the prediction at assimilation; a declared model must say the same).  The adaptive filters act on the stream
    named by their ``adaptive_stream`` option (default ``"gps"``).
    """

    name: str
    times: np.ndarray
    values: np.ndarray
    R: np.ndarray
    h: Callable[[np.ndarray], np.ndarray]
    quaternion: bool = False
    params: np.ndarray | None = None  # (n, k) per-sample parameters of h(x, params[j]) (bearings), or None
    # (n, m, m) the covariance the innovation gate judges one sample by, or None (R): a stream whose R is the
    # white equivalent of errors correlated from sample to sample (bearings) is weighed by it, but an outlier
    # is one sample far outside its own noise (estimation.gating)
    R_gate: np.ndarray | None = None

    def __post_init__(self):
        times = np.asarray(self.times, dtype=float)
        values = np.asarray(self.values, dtype=float)
        if times.ndim != 1:
            raise ValueError(f"stream {self.name!r}: times must have shape (n,), got {times.shape}")
        if values.ndim == 1:
            values = values[:, None]
        if values.ndim != 2 or values.shape[0] != times.shape[0]:
            raise ValueError(
                f"stream {self.name!r}: values must have shape ({times.shape[0]}, m), got {np.shape(self.values)}"
            )
        m = values.shape[1]
        R = np.asarray(self.R, dtype=float)
        if R.shape == (m, m):
            R = np.broadcast_to(R, (times.shape[0], m, m))
        if R.shape != (times.shape[0], m, m):
            raise ValueError(
                f"stream {self.name!r}: R must have shape ({m}, {m}) or ({times.shape[0]}, {m}, {m}), got {R.shape}"
            )
        if not np.all(np.isfinite(times)):
            raise ValueError(f"stream {self.name!r}: times must be finite")
        if isinstance(self.h, MeasurementModel) and self.h.quaternion != bool(self.quaternion):
            raise ValueError(f"stream {self.name!r}: quaternion={self.quaternion} but its model {self.h.name!r} "
                             f"{'is' if self.h.quaternion else 'is not'} a quaternion")
        x_probe = np.zeros((2, model.N_STATE)) + np.eye(1, model.N_STATE, 3)
        if self.params is not None:
            params = np.asarray(self.params, dtype=float)
            if params.ndim != 2 or params.shape[0] != times.shape[0] or times.shape[0] == 0:
                raise ValueError(f"stream {self.name!r}: params must have shape ({times.shape[0]}, k), n >= 1")
            object.__setattr__(self, "params", params)
            probe = np.asarray(self.h(x_probe, params[0]))
        else:
            probe = np.asarray(self.h(x_probe))
        if probe.shape != (2, m):
            raise ValueError(f"stream {self.name!r}: h returns shape {probe.shape[1:]} for values of width {m}")
        if self.R_gate is not None:
            R_gate = np.asarray(self.R_gate, dtype=float)
            if R_gate.shape != R.shape:
                raise ValueError(f"stream {self.name!r}: R_gate must have the shape of R {R.shape}, got {R_gate.shape}")
            object.__setattr__(self, "R_gate", R_gate)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "R", R)

    @property
    def dim(self) -> int:
        return self.values.shape[1]

    def __len__(self) -> int:
        return self.times.shape[0]


def _cov(cov, n: int, m: int, name: str) -> np.ndarray:
    """Accept a scalar sigma, per-axis sigmas (m,), a covariance (m, m) or (n, m, m)."""
    c = np.asarray(cov, dtype=float)
    if c.ndim == 0:
        return np.eye(m) * c**2
    if c.shape == (m,):
        return np.diag(c**2)
    if c.shape in ((m, m), (n, m, m)):
        return c
    raise ValueError(
        f"{name}: noise must be a sigma, ({m},) sigmas or a ({m},{m})/({n},{m},{m}) covariance, got {c.shape}"
    )


def euler_to_quaternion_ut(euler: np.ndarray, cov: np.ndarray, rule: SigmaRule = CUBATURE):
    """AHRS Euler angles [roll pitch yaw] (n, 3) with covariance (3, 3) or (n, 3, 3) -> e_m (n, 4), R (n, 4, 4).

    Unscented transform of the ZYX Euler -> quaternion map (Terra et al. 2014), all
    samples at once.  e_m is the quaternion of the measured angles; R is the sigma
    point covariance about it (the sigma quaternions sign-aligned to e_m first) plus,
    in the radial direction e_m e_m^T, the mean tangent variance trace(R_UT)/3.

    Why the radial term: the UT covariance is rank 3 (the spread is tangent to the unit
    sphere), and the radial innovation 1 - e_m . e_hat ~ theta^2/8 is second order and
    always of one sign.  With a near-zero radial variance it dominated the innovation
    covariance after a large attitude correction and (in the synthetic flight tests)
    made the gyro biases overconfident by a factor ~3 in sigma; the radial component
    carries no attitude information, so giving it a tangent-sized variance leaves a
    3-dof attitude update (AHRS NIS mean 3.0 instead of 3.9).
    """
    euler = np.asarray(euler, dtype=float)
    if euler.ndim != 2 or euler.shape[1] != 3:
        raise ValueError(f"AHRS Euler angles must have shape (n, 3), got {euler.shape}")
    n = euler.shape[0]
    C = np.broadcast_to(_cov(cov, n, 3, "ahrs"), (n, 3, 3))
    q_m = model.euler_to_quaternion(euler[:, 0], euler[:, 1], euler[:, 2])
    finite = np.all(np.isfinite(euler), axis=1) & np.all(np.isfinite(C), axis=(1, 2))
    R = np.full((n, 4, 4), np.nan)
    if np.any(finite):
        S = np.linalg.cholesky(C[finite])  # (k, 3, 3)
        unit, _, wc = sigma_points_from_sqrt(np.zeros(3), np.eye(3), rule)  # (npts, 3) offsets
        pts = euler[finite][:, None, :] + np.einsum("kij,pj->kpi", S, unit)
        qs = model.euler_to_quaternion(pts[..., 0], pts[..., 1], pts[..., 2])  # (k, npts, 4)
        qc = q_m[finite][:, None, :]
        qs = attitude.align(qs, qc)
        D = qs - qc
        Rt = np.einsum("p,kpi,kpj->kij", wc, D, D)
        # the radial direction q_m carries no attitude information: give it the mean tangent variance
        radial = np.trace(Rt, axis1=1, axis2=2)[:, None, None] / 3.0
        R[finite] = Rt + radial * np.einsum("ki,kj->kij", q_m[finite], q_m[finite])
    return q_m, R


def ahrs_stream(times, euler, cov, name: str = "ahrs", rule: SigmaRule = CUBATURE) -> MeasurementStream:
    """AHRS attitude stream: Euler angles [rad] (n, 3) and their noise -> quaternion measurement."""
    q_m, R = euler_to_quaternion_ut(euler, cov, rule)
    return MeasurementStream(name, times, q_m, R, model.h_quaternion, quaternion=True)


def tas_stream(times, tas, sigma: float, wind_sigma: float = DEFAULT_WIND_SIGMA, name: str = "tas"):
    """Pitot TAS stream, R = sigma^2 + wind_sigma^2.

    Eq. (9) models TAS as the norm of the body velocity, i.e. no wind; the filter's
    velocity is ground-relative, so the real TAS differs by the along-track wind.
    ``wind_sigma`` [m/s] inflates R for that unmodelled error; the default 3.5 m/s is
    the rms along-track component of a 5 m/s wind over random headings (5/sqrt(2)).
    Set it to 0 for the paper's model or for windless synthetic data.
    """
    tas = np.asarray(tas, dtype=float).reshape(-1, 1)
    R = np.array([[float(sigma) ** 2 + float(wind_sigma) ** 2]])
    return MeasurementStream(name, times, tas, R, model.h_tas)


def baro_stream(times, altitude, sigma: float, name: str = "baro") -> MeasurementStream:
    """Barometric altitude H = -z_E [m] above the origin."""
    alt = np.asarray(altitude, dtype=float).reshape(-1, 1)
    return MeasurementStream(name, times, alt, np.array([[float(sigma) ** 2]]), model.h_baro)


def gps_stream(times, north_east, noise, name: str = "gps") -> MeasurementStream:
    """GPS horizontal position (n, 2) [m, NED]; noise a sigma, (2,) sigmas, (2,2) or (n,2,2) covariance."""
    ne = np.asarray(north_east, dtype=float)
    return MeasurementStream(name, times, ne, _cov(noise, ne.shape[0], 2, name), model.h_gps)


def camera_stream(times, north_east, cov, name: str = "camera") -> MeasurementStream:
    """Camera gate fixes: CG north/east at the passage (n, 2) with their covariance (n, 2, 2) or (2, 2)."""
    ne = np.asarray(north_east, dtype=float)
    return MeasurementStream(name, times, ne, _cov(cov, ne.shape[0], 2, name), model.h_camera)


@dataclass(frozen=True)
class Events:
    """Time-ordered measurement events: ``time (E,)``; their samples in order, ``stream (S,)``, ``sample (S,)``,
    event e holding ``start[e]:start[e + 1]``; ``items``: per event the (stream, sample) pairs."""

    time: np.ndarray
    start: np.ndarray
    stream: np.ndarray
    sample: np.ndarray

    @property
    def items(self) -> list[list[tuple[int, int]]]:
        return [list(zip(self.stream[a:b].tolist(), self.sample[a:b].tolist(), strict=True))
                for a, b in zip(self.start[:-1], self.start[1:], strict=True)]


def merge_streams(streams: Sequence[MeasurementStream], tol: float = 1e-9) -> Events:
    """Merge streams into time-ordered events; samples within ``tol`` seconds of an event's first share it.

    The event time is the earliest stamp of the group; inside an event the samples are in time order, then
    in the order of ``streams``, then of their index.
    """
    if not streams:
        z = np.zeros(0, dtype=np.int64)
        return Events(np.zeros(0), np.zeros(1, dtype=np.int64), z, z)
    t = np.concatenate([s.times for s in streams])
    sid = np.concatenate([np.full(len(s), i) for i, s in enumerate(streams)]).astype(np.int64)
    jid = np.concatenate([np.arange(len(s)) for s in streams]).astype(np.int64)
    order = np.lexsort((jid, sid, t))
    t, sid, jid = t[order], sid[order], jid[order]
    first = np.r_[True, np.diff(t) > tol] if t.size else np.zeros(0, dtype=bool)  # a gap > tol starts an event
    start = np.flatnonzero(first)
    span = np.maximum.reduceat(t, start) - t[start] if t.size else np.zeros(0)
    if np.any(span > tol):  # a chain of stamps closer than tol but wider than it: the events one by one
        first[:] = False
        s0 = None
        for k in range(t.shape[0]):
            if s0 is None or t[k] - s0 > tol:
                s0, first[k] = t[k], True
        start = np.flatnonzero(first)
    return Events(t[start], np.r_[start, t.shape[0]].astype(np.int64), sid, jid)


@dataclass
class MeasurementVector:
    """The measurement vector of one instant (variable dimension): the samples present, stacked.

    ``y (m,)``, block-diagonal ``R (m, m)``, the functions ``hs``, per sample its stream name,
    sample index and slice in y; ``quat_slices`` of quaternion blocks; ``adaptive_slice`` of the
    adaptive stream (GPS) or None; ``models``: the streams' h per sample (unbound: the compiled backend
    reads their declared structure, :meth:`estimation.fastukf.FastUKF.plan`).
    """

    names: list[str]
    indices: list[int]
    slices: list[slice]
    quat_slices: list[slice]
    hs: list
    y: np.ndarray
    R: np.ndarray
    adaptive_slice: slice | None
    models: tuple
    params: np.ndarray | None = None  # (b, k) parameters of the samples with per-sample h (bearings), in order
    R_gate: np.ndarray | None = None  # (m, m) R of the gate where a stream has its own (MeasurementStream.R_gate)

    @property
    def adaptive_index(self) -> int | None:
        """The adaptive stream's sample among ``slices`` (its entry of a per-sample keep mask), or None."""
        sl = self.adaptive_slice
        return None if sl is None else [s.start for s in self.slices].index(sl.start)


def _layout(streams, key, adaptive_name):
    names, slices, quat, hs = [], [], [], []
    start = 0
    adaptive_slice = None
    for s_idx in key:
        s = streams[s_idx]
        sl = slice(start, start + s.dim)
        names.append(s.name)
        slices.append(sl)
        if s.quaternion:
            quat.append(sl)
        if s.name == adaptive_name and adaptive_slice is None:
            adaptive_slice = sl
        hs.append(s.h)
        start += s.dim
    return names, slices, quat, hs, adaptive_slice, tuple(hs), start


def stack_measurements(streams, items, adaptive_name: str = "gps", cache: dict | None = None):
    """Stack the samples ``items`` = [(stream index, sample index), ...] of one instant.

    Returns a :class:`MeasurementVector` (None if ``items`` is empty).  ``cache`` (a dict the
    caller keeps) memoises the layout per combination of streams.
    """
    if not items:
        return None
    key = tuple(s_idx for s_idx, _ in items)
    layout = cache.get(key) if cache is not None else None
    if layout is None:
        layout = _layout(streams, key, adaptive_name)
        if cache is not None:
            cache[key] = layout
    names, slices, quat, hs, adaptive_slice, models, m = layout
    y = np.concatenate([streams[s_idx].values[j] for s_idx, j in items])
    R = np.zeros((m, m))  # block-diagonal R of the sensors present
    for sl, (s_idx, j) in zip(slices, items, strict=True):
        R[sl, sl] = streams[s_idx].R[j]
    params = None
    if any(streams[s_idx].params is not None for s_idx, _ in items):  # h(x, params[j]): bind each sample's
        rows = [streams[s_idx].params[j] for s_idx, j in items if streams[s_idx].params is not None]
        params = np.ascontiguousarray(rows, dtype=float)
        hs = [h if streams[s_idx].params is None else partial(h, params=streams[s_idx].params[j])
              for h, (s_idx, j) in zip(hs, items, strict=True)]
    R_gate = None
    if any(streams[s_idx].R_gate is not None for s_idx, _ in items):
        R_gate = R.copy()
        for sl, (s_idx, j) in zip(slices, items, strict=True):
            if streams[s_idx].R_gate is not None:
                R_gate[sl, sl] = streams[s_idx].R_gate[j]
    return MeasurementVector(names, [j for _, j in items], slices, quat, hs, y, R, adaptive_slice, models, params,
                             R_gate)
