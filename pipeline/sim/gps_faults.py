"""GPS faults injected into a telemetry table (bench and tests of Smoother 4; docs/graph.md, "Faults").

``inject_fault(table, origin, fault) -> (table, window)``: a copy of the telemetry contract table
with one fault on its GPS rows, and the fault's ``(start, end)`` [s].  Kinds (``GpsFault.kind``):

* ``outlier``: one fix displaced by ``magnitude`` m;
* ``step``: every fix in ``[start, start + duration]`` displaced by ``magnitude`` m;
* ``ramp``: the offset grows linearly to ``magnitude`` over ``ramp`` s, then holds to the end
  (drag-off spoofing);
* ``gap``: no fix in the window (rows kept, GPS cells empty);
* ``freeze``: the last fix before the window repeated through it.

Offsets are horizontal, along ``direction`` (rad from north towards east).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

FAULT_KINDS = ("outlier", "step", "ramp", "gap", "freeze")


@dataclass(frozen=True)
class GpsFault:
    kind: str
    start: float  # s
    duration: float = 10.0  # s (an outlier: the one fix at or after start)
    magnitude: float = 100.0  # m
    direction: float = 0.0  # rad from north towards east
    ramp: float = 3.0  # s to reach the magnitude (kind "ramp")

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"GPS fault kind must be one of {FAULT_KINDS}, got {self.kind!r}")


def inject_fault(table: pd.DataFrame, origin, fault: GpsFault) -> tuple[pd.DataFrame, tuple[float, float]]:
    """The table with the fault applied to its GPS columns, and the fault window (module docstring)."""
    out = table.copy()
    has = np.isfinite(out["gps_lat"].to_numpy(float)) & np.isfinite(out["gps_lon"].to_numpy(float))
    t = out["time"].to_numpy(float)
    rows = np.flatnonzero(has)
    tg = t[rows]
    if fault.kind == "outlier":
        hit = rows[np.searchsorted(tg, fault.start)][None]
        window = (float(t[hit[0]]), float(t[hit[0]]))
    else:
        hit = rows[(tg >= fault.start) & (tg <= fault.start + fault.duration)]
        window = (fault.start, fault.start + fault.duration)
    alt = out["gps_alt"].to_numpy(float) if "gps_alt" in out else np.zeros(len(out))
    ned = origin.to_ned(out["gps_lat"].to_numpy(float)[hit], out["gps_lon"].to_numpy(float)[hit],
                        np.nan_to_num(alt[hit]))
    if fault.kind == "gap":
        out.loc[out.index[hit], [c for c in ("gps_lat", "gps_lon", "gps_alt") if c in out]] = np.nan
        return out, window
    if fault.kind == "freeze":
        before = rows[rows < (hit[0] if len(hit) else len(out))]
        if len(before):
            for c in ("gps_lat", "gps_lon", "gps_alt"):
                if c in out:
                    out.loc[out.index[hit], c] = out[c].to_numpy(float)[before[-1]]
        return out, window
    size = np.full(len(hit), fault.magnitude)
    if fault.kind == "ramp":
        size *= np.clip((t[hit] - fault.start) / max(fault.ramp, 1e-9), 0.0, 1.0)
    ned[:, 0] += size * np.cos(fault.direction)
    ned[:, 1] += size * np.sin(fault.direction)
    lla = origin.to_geodetic(ned)
    out.loc[out.index[hit], "gps_lat"] = lla[:, 0]
    out.loc[out.index[hit], "gps_lon"] = lla[:, 1]
    return out, window
