"""The rows of a log put in time order, one row per stamp (docs/telemetry.md, "Rows and stamps").

Real loggers write one row per sensor message as it arrives: several rows share a stamp (an IMU
row and an AHRS row at the same instant), a message buffered by a slower bus is written after
rows stamped later (a row "goes back" by up to one message period), and a bus retry writes the
same record twice.  :func:`order_rows` turns such a table into the contract's one row per
stamp, strictly increasing, and refuses what cannot be one flight's clock:

- a row earlier than a previous row by more than ``REORDER_LIMIT`` (1 s): that is no buffered
  message (the slowest sensor of a flight log, a 1 Hz GNSS, is one period = 1 s late at most)
  but a clock reset, a GPS-week rollover or two logs joined;
- two *different* values of one column at the same stamp: two samples of one sensor cannot
  share an instant (a clock coarser than the sensor's period).

Rows keep their original numbers for every later message (``rows``: 0-based data row of the
first row of each stamp).
"""

from __future__ import annotations

import numpy as np

from pipeline.errors import RacepathError
from pipeline.io.columns import describe_rows

REORDER_LIMIT = 1.0  # s: a buffered message is at most one period of a 1 Hz GNSS late


def order_rows(values: dict[str, np.ndarray], src: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``values`` (column -> (n,) float, with ``time``) sorted by time and merged per stamp.

    Returns the new columns and, per output row, the 0-based data row it came from (its
    stamp's first row).  Raises naming the rows for a jump back beyond REORDER_LIMIT and
    for a column with two different values at one stamp.
    """
    t = values["time"]
    n = len(t)
    rows = np.arange(n)
    if n > 1 and np.any(np.diff(t) < 0):
        back = np.maximum.accumulate(t)[:-1] - t[1:]  # how far each row lies before the latest stamp so far
        late = np.flatnonzero(back > REORDER_LIMIT) + 1
        if len(late):
            k = late[0]
            raise RacepathError(
                f"{src}: column 'time' goes back by {back[k - 1]:.6g} s at {describe_rows(late)} (first: "
                f"{t[k]:.6g} s after {np.max(t[:k]):.6g} s): more than {REORDER_LIMIT:g} s is no late message but a "
                f"clock reset or two logs joined; split the log there"
            )
        order = np.argsort(t, kind="stable")
        values = {c: v[order] for c, v in values.items()}
        rows = rows[order]
        t = values["time"]
    if n < 2 or np.all(np.diff(t) > 0):
        return values, rows
    starts = np.flatnonzero(np.r_[True, np.diff(t) > 0])
    merged = {"time": t[starts]}
    for c, v in values.items():
        if c == "time":
            continue
        present = ~np.isnan(v)
        count = np.add.reduceat(present.astype(np.int64), starts)
        with np.errstate(invalid="ignore"):  # fmin/fmax of an all-NaN stamp: NaN, no sample there
            lo, hi = np.fmin.reduceat(v, starts), np.fmax.reduceat(v, starts)
        clash = np.flatnonzero((count > 1) & (lo != hi))
        if len(clash):
            g = clash[0]
            end = starts[g + 1] if g + 1 < len(starts) else n
            both = rows[starts[g]:end][present[starts[g]:end]]
            raise RacepathError(
                f"{src}: column '{c}' has different values at the same stamp {t[starts[g]]:.6g} s "
                f"({describe_rows(np.sort(both))}: {v[starts[g]:end][present[starts[g]:end]][:2].tolist()}) and at "
                f"{len(clash) - 1} more stamps: two samples of one sensor cannot share an instant (a clock coarser "
                f"than the sensor's period?)"
            )
        merged[c] = hi
    return merged, rows[starts]


def widen_long(frame, src: str):
    """A long (tidy) table ``time, channel, value`` -> the wide table, one column per channel.

    Used when the file has exactly the columns ``time``, ``channel`` and ``value`` (docs/telemetry.md);
    the channels are the logger's names (a column map applies after).  The same (time, channel)
    twice with the same value is one sample; with two values it raises naming the rows.
    """
    import pandas as pd

    from pipeline.io.columns import numeric_column

    time = numeric_column(frame["time"], src, "'time'")
    value = numeric_column(frame["value"], src, "'value'")
    channel = frame["channel"].astype("string").str.strip().to_numpy(dtype=object, na_value="")
    empty = np.flatnonzero((channel == "") & ~np.isnan(value))
    if len(empty):
        raise RacepathError(f"{src}: column 'channel' is empty at {describe_rows(empty)}")
    long = pd.DataFrame({"time": time, "channel": channel, "value": value, "row": np.arange(len(frame))})
    long = long[~np.isnan(value)]
    if np.isnan(long["time"].to_numpy()).any():
        bad = long["row"].to_numpy()[np.isnan(long["time"].to_numpy())]
        raise RacepathError(f"{src}: column 'time' is empty at {describe_rows(bad)}")
    long = long.drop_duplicates(["time", "channel", "value"])
    clash = long.duplicated(["time", "channel"], keep=False).to_numpy()
    if clash.any():
        first = long[clash].iloc[0]
        same = (long["time"] == first["time"]).to_numpy() & (long["channel"] == first["channel"]).to_numpy()
        both = long[clash & same]
        raise RacepathError(
            f"{src}: channel '{first['channel']}' has different values at the same stamp {first['time']:.6g} s "
            f"({describe_rows(both['row'].to_numpy())}): two samples of one sensor cannot share an instant"
        )
    wide = long.pivot(index="time", columns="channel", values="value")
    wide.columns = [str(c) for c in wide.columns]
    return wide.reset_index()


def is_long(frame) -> bool:
    """True for the long layout: exactly the columns ``time``, ``channel``, ``value``."""
    return sorted(map(str, frame.columns)) == ["channel", "time", "value"]
