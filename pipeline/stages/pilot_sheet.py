"""The pilot's sheet: per gate and lap the passage time, speed, height, bank, offset from the gate
centre and load factor; splits, lap times, the maximum load factor; the laps' lines on a map.

Also the map exports (pipeline.io.exports) of the same path. Written into a run folder by the
job (``pilot_sheet.md``, ``pilot_map.png``, ``pilot_passages.csv``, ``path.*``).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline.io.atomic import atomic_path, write_table, write_text  # noqa: E402
from pipeline.io.exports import write_exports  # noqa: E402
from pipeline.stages.flight_path import best_variant, lap_times, passages, passages_frame, path_frame  # noqa: E402

SHEET_COLUMNS = {"lap": "Lap", "gate_id": "Gate", "time": "t [s]", "split": "split [s]", "speed": "speed [km/h]",
                 "height": "height [m]", "bank": "bank [deg]", "lateral": "off centre [m]",
                 "load_factor": "load [g]"}


def _markdown(frame: pd.DataFrame, laps: pd.DataFrame, path: pd.DataFrame, variant: str, track) -> str:
    show = frame.copy()
    show["speed"] = show["speed"] * 3.6
    lines = [f"# Pilot's sheet: {track.name}", "",
             f"From the estimate of **{variant}**. Height above the water (the gates' base plane); bank = roll; "
             "off centre along the gate line, + right of the flight direction; load factor = lift / weight.", "",
             "| " + " | ".join(SHEET_COLUMNS.values()) + " |", "|" + "---:|" * len(SHEET_COLUMNS)]
    for r in show.itertuples():
        vals = [str(r.lap), r.gate_id, f"{r.time:.3f}", "" if np.isnan(r.split) else f"{r.split:.3f}",
                f"{r.speed:.0f}", f"{r.height:.1f}", f"{r.bank:+.0f}", f"{r.lateral:+.1f}", f"{r.load_factor:.1f}"]
        lines.append("| " + " | ".join(vals) + " |")
    lines += ["", "## Lap times", ""]
    if len(laps):
        lines += ["| Lap | start [s] | lap time [s] | |", "|---:|---:|---:|---|"]
        lines += [f"| {r.lap} | {r.start:.3f} | {r.time:.3f} | "
                  f"{'to the next start' if r.complete else 'to its last gate'} |" for r in laps.itertuples()]
    else:
        lines.append("No lap time: no lap start (first gate) followed by another gate on the path.")
    i = int(np.nanargmax(path["load_factor"].to_numpy()))
    t_max = float(path["time"].iloc[i])
    before = frame[frame["time"] <= t_max].tail(1)
    where = f"after {before['gate_id'].iloc[0]} lap {before['lap'].iloc[0]}" if len(before) else "before the start"
    lines += ["", f"Maximum load factor **{path['load_factor'].iloc[i]:.1f} g** at t = {t_max:.2f} s ({where}), "
              f"speed {3.6 * path['speed'].iloc[i]:.0f} km/h, bank {path['roll'].iloc[i]:+.0f} deg.", "",
              "![laps on the map](pilot_map.png)", "",
              "Map files: [GeoJSON](path.geojson), [KML (Google Earth)](path.kml), [GPX](path.gpx), "
              "[CSV](path.csv) (time, lat, lon, alt, speed, attitude, load, 0.99 ellipse)."]
    return "\n".join(lines) + "\n"


def _map(out: Path, path: pd.DataFrame, frame: pd.DataFrame, track) -> None:
    from pipeline.io.exports import lap_of

    fig, ax = plt.subplots(figsize=(9, 7))
    laps = lap_of(path["time"].to_numpy(), frame)
    for lap in np.unique(laps):
        seg = path[laps == lap]
        ax.plot(seg["east"], seg["north"], lw=1.2, label="before the first gate" if lap == 0 else f"lap {lap}")
    for gid, gate in track.gates.items():
        ax.plot(gate.pylons[:, 1], gate.pylons[:, 0], "o-", color="tab:red" if gate.colour == "red" else "tab:blue",
                ms=4)
        ax.annotate(gid, gate.centre[[1, 0]], textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Laps flown (estimate)")
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png", bbox_inches="tight")
    plt.close(fig)


def write_pilot_sheet(folder: str | Path, estimates: dict, track, tel, variant: str | None = None) -> str:
    """Sheet, map, passages table and map exports of the preferred (or named) variant; returns its key."""
    folder = Path(folder)
    est = best_variant(estimates, variant)
    path = path_frame(est, track, tel)
    frame = passages_frame(passages(path, track))
    laps = lap_times(frame, track)
    write_table(folder / "pilot_passages.csv", frame)
    _map(folder / "pilot_map.png", path, frame, track)
    write_text(folder / "pilot_sheet.md", _markdown(frame, laps, path, est.variant.label, track))
    write_exports(folder, path, frame, track, est.variant.label)
    return est.variant.key
