"""racepath telemetry FILE: validate a log and print per-sensor rates, durations, gaps and ranges."""

from __future__ import annotations

import numpy as np

from pipeline.io.telemetry import GAP_FACTOR, UNITS, Series, load_telemetry
from pipeline.io.track import default_track_path, load_track

HELP = "Validate a telemetry log (CSV/Parquet) and print per-sensor rates, durations, gaps and value ranges."

_GPS_UNITS = {"north": "m", "east": "m"}
_DEGREES = {"rad": "deg", "rad/s": "deg/s"}


def add_arguments(parser):
    parser.add_argument("file", help="telemetry .csv or .parquet (contract: docs/telemetry.md)")
    parser.add_argument("--columns", metavar="MAP", help="column-map YAML for another logger's names and units")
    parser.add_argument(
        "--gates", default=str(default_track_path()), help="track whose origin defines local NED (default: embedded)"
    )


def _range(name: str, values: np.ndarray) -> str:
    unit = UNITS.get(name) or _GPS_UNITS.get(name, "")
    unit = "" if unit == "1" else unit
    lo, hi = round(float(np.min(values)), 6), round(float(np.max(values)), 6)  # no 1e-09 noise on screen
    digits = 7 if unit == "deg" else 4  # lat/lon to ~1 cm
    text = f"{name:<9} {lo:>11.{digits}g} .. {hi:<11.{digits}g} {unit}"
    if unit in _DEGREES:
        text += f" ({np.degrees(lo):.0f}..{np.degrees(hi):.0f} {_DEGREES[unit]})"
    return text


def _row(sensor: str, s: Series) -> list[str]:
    gaps = s.gaps(GAP_FACTOR)
    steps = np.diff(s.time)
    largest = float(steps.max()) if len(steps) else float("nan")
    head = (
        f"{sensor:<5} {len(s):>7} {s.rate:8.2f} {s.duration:9.2f} {s.time[0]:9.2f} {s.time[-1]:9.2f} "
        f"{largest:8.3f} {len(gaps):5d}"
    )
    lines = [head] + [f"{'':6}{_range(n, s.column(n))}" for n in s.names]
    if len(gaps):
        k = int(np.argmax(gaps[:, 1] - gaps[:, 0]))
        lines.append(f"{'':6}largest gap {gaps[k, 1] - gaps[k, 0]:.3f} s from {gaps[k, 0]:.3f} to {gaps[k, 1]:.3f} s")
    return lines


def main(args) -> int:
    track = load_track(args.gates)
    tel = load_telemetry(args.file, track, columns=args.columns)
    print(f"telemetry {tel.source}  ({tel.start:.2f}..{tel.end:.2f} s, NED origin of '{track.name}')")
    print(
        f"{'sensor':<5} {'samples':>7} {'rate Hz':>8} {'duration':>9} {'first s':>9} {'last s':>9} {'max dt':>8} gaps"
    )
    for sensor, series in tel.sensors().items():
        if not tel.has(sensor):
            note = " (the altitude: GNSS height above the origin, gps_alt)" if sensor == "baro" and len(series) else ""
            print(f"{sensor:<5} {'absent':>7}{note}")
            continue
        print("\n".join(_row(sensor, series)))
        if sensor == "gps":
            for name in tel.gps_raw.names:
                print(f"{'':6}{_range(name, tel.gps_raw.column(name))}")
    print(f"rate from the median step; gaps: steps longer than {GAP_FACTOR:g} median steps")
    return 0
