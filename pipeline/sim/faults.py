"""GPS faults injected into a simulated race (scenario key ``gps.faults``), with their truth.

Each fault is a mapping with a ``kind`` and its time span (docs/scenario.md, "GPS faults"):

==========  ==============================================================================================
kind        effect on the fixes stamped in [start, end] (an ``outlier`` has one ``time`` instead)
==========  ==============================================================================================
outlier     one fix displaced by ``magnitude`` m in a random horizontal direction
step        every fix displaced by ``magnitude`` m (one random direction), back to truth at ``end``
ramp        drag-off spoofing: the displacement grows linearly from 0 to ``magnitude`` m over ``ramp`` s,
            then holds until ``end``
frozen      the receiver repeats the last fix before ``start`` (a stuck position)
dropout     no fix
late        each fix is the position ``delay`` s earlier (stamped late; up to 0.5 s in real receivers)
jam         extra white noise of ``magnitude`` m per axis plus a slowly turning offset of ``magnitude`` m;
            with ``reported: true`` the receiver shows it (satellites drop, HDOP rises), else its
            sats/HDOP stay nominal (a spoofer's or a jammer's that the receiver does not notice)
==========  ==============================================================================================

The simulator then writes ``gps_sats`` and ``gps_hdop`` columns (nominal ``SATS_NOMINAL``,
``HDOP_NOMINAL`` outside reported faults) and the per-stamp ``fault`` kind in the GPS truth table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import RacepathError

KINDS = ("outlier", "step", "ramp", "frozen", "dropout", "late", "jam")
SATS_NOMINAL, HDOP_NOMINAL = 14, 0.9
SATS_JAMMED = 5
OUTLIER_HALF_WIDTH = 1e-6  # s: an outlier is the one fix nearest to its time
_KEYS = {"kind", "start", "end", "time", "magnitude", "ramp", "delay", "reported"}


@dataclass(frozen=True)
class Fault:
    kind: str
    start: float
    end: float
    magnitude: float = 0.0  # m
    ramp: float = 3.0  # s (ramp)
    delay: float = 0.5  # s (late)
    reported: bool = False  # jam: the receiver's sats/HDOP show it


def parse_faults(value, src: str, key: str) -> tuple[Fault, ...]:
    """Validate the ``gps.faults`` list; errors name the file and the dotted key."""
    if not isinstance(value, list):
        raise RacepathError(f"{src}: key '{key}': must be a list of faults, got {type(value).__name__}")
    out = []
    for i, f in enumerate(value):
        where = f"{key}[{i}]"
        if not isinstance(f, dict):
            raise RacepathError(f"{src}: key '{where}': must be a mapping, got {type(f).__name__}")
        for k in f:
            if k not in _KEYS:
                raise RacepathError(f"{src}: key '{where}.{k}': unknown key (allowed: {', '.join(sorted(_KEYS))})")
        kind = f.get("kind")
        if kind not in KINDS:
            raise RacepathError(f"{src}: key '{where}.kind': must be one of {', '.join(KINDS)}, got {kind!r}")

        def num(k, default, lo, hi, f=f, where=where):
            v = f.get(k, default)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and lo <= v <= hi):
                raise RacepathError(f"{src}: key '{where}.{k}': must be a number in [{lo}, {hi}], got {v!r}")
            return float(v)

        if kind == "outlier":
            if "start" in f or "end" in f:
                raise RacepathError(f"{src}: key '{where}': an outlier has a 'time', not start/end")
            t = num("time", None, 0.0, 1e6)
            start, end = t - OUTLIER_HALF_WIDTH, t + OUTLIER_HALF_WIDTH
        else:
            start, end = num("start", None, 0.0, 1e6), num("end", None, 0.0, 1e6)
            if end <= start:
                raise RacepathError(f"{src}: key '{where}.end': = {end} must be after start = {start}")
        reported = f.get("reported", False)
        if not isinstance(reported, bool):
            raise RacepathError(f"{src}: key '{where}.reported': must be true or false, got {reported!r}")
        out.append(Fault(kind, start, end, num("magnitude", 0.0, 0.0, 1e5), num("ramp", 3.0, 0.0, 600.0),
                         num("delay", 0.5, 0.0, 10.0), reported))
    return tuple(out)


@dataclass(frozen=True)
class FaultedGps:
    measured: np.ndarray  # (n, 3) NED, NaN rows for missing fixes
    kind: np.ndarray  # (n,) fault kind per stamp ("" = none)
    sats: np.ndarray  # (n,) satellites the receiver reports
    hdop: np.ndarray  # (n,) HDOP the receiver reports


def _direction(rng) -> np.ndarray:
    a = rng.uniform(0.0, 2.0 * np.pi)
    return np.array([np.cos(a), np.sin(a), 0.0])


def apply_faults(t: np.ndarray, measured: np.ndarray, position, noise: float, faults, rng) -> FaultedGps:
    """Faults applied to the fixes ``measured (n, 3)`` at stamps ``t``; ``position(t)`` is the true path."""
    meas = np.array(measured, dtype=float, copy=True)
    kind = np.full(len(t), "", dtype=object)
    sats = np.full(len(t), float(SATS_NOMINAL))
    hdop = np.full(len(t), HDOP_NOMINAL)
    for f in faults:
        if f.kind == "outlier":
            sel = np.zeros(len(t), bool)
            if len(t):
                sel[int(np.argmin(np.abs(t - 0.5 * (f.start + f.end))))] = True
        else:
            sel = (t >= f.start) & (t <= f.end)
        if not sel.any():
            continue
        kind[sel] = f.kind
        tau = t[sel] - f.start
        if f.kind in ("outlier", "step"):
            meas[sel] += f.magnitude * _direction(rng)
        elif f.kind == "ramp":
            grow = np.clip(tau / f.ramp, 0.0, 1.0) if f.ramp > 0 else np.ones_like(tau)
            meas[sel] += f.magnitude * grow[:, None] * _direction(rng)
        elif f.kind == "frozen":
            before = np.nonzero((t < f.start) & np.all(np.isfinite(meas), axis=1))[0]
            meas[sel] = meas[before[-1]] if len(before) else np.nan
        elif f.kind == "dropout":
            meas[sel] = np.nan
        elif f.kind == "late":
            meas[sel] = np.asarray(position(t[sel] - f.delay)) + (meas[sel] - np.asarray(position(t[sel])))
        elif f.kind == "jam":
            heading = rng.uniform(0.0, 2.0 * np.pi) + np.radians(2.0) * tau  # the offset turns slowly
            offset = f.magnitude * np.column_stack([np.cos(heading), np.sin(heading), np.zeros_like(tau)])
            meas[sel] += offset + rng.normal(0.0, f.magnitude, (int(sel.sum()), 3)) * [1.0, 1.0, 0.0]
            if f.reported:
                sats[sel] = SATS_JAMMED
                hdop[sel] = HDOP_NOMINAL * np.hypot(noise, np.hypot(f.magnitude, f.magnitude)) / max(noise, 1e-9)
    return FaultedGps(meas, kind, sats, hdop)
