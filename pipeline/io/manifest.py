"""A batch manifest (``racepath batch``): the flights to run, or a Monte Carlo study.

YAML::

    flights:                      # each one is what `racepath run` takes
      - name: friday-run-1        # folder name under --out (unique; letters, digits, - _ .)
        telemetry: logs/fri1.csv  # required; paths relative to the manifest's folder
        video: video/fri1.mp4     # optional, and camera, video_offset (s or auto), fixes,
        columns: vn300.yaml       #   columns, gates, laps, truth (a simulated race folder),
        variants: [smoother3_g]   #   variants, sensors
    monte_carlo:                  # simulated races, no video: fixes drawn from the truth
      seeds: {from: 1, count: 100}   # or a list [1, 2, 3]
      scenarios: {paper: null, outliers: faults/outliers.yaml}   # name: scenario file (null: default)
      gates: gates.yaml           # optional: the embedded track
      laps: 1                     # optional: the track's
      variants: [filter3, smoother3_g]   # optional: all 12
      fixes: truth                # truth (default: the vision's timing model) | none
      sensors: specs.yaml         # optional: the filters' sensor specs (default: the built-in ones)
      sim_noise: specs            # specs (default): the simulated sensors err as those specs say
                                  #   (pipeline.sim.spec_noise; the credibility test) | scenario:
                                  #   as the scenario file says (a world the filters do not assume)

CSV: one row per flight, the same keys as columns (``name`` and ``telemetry`` required).
Every error names the file and the flight or key.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pipeline.errors import RacepathError
from pipeline.io.strict_yaml import brief, read_yaml

FLIGHT_KEYS = {"name", "telemetry", "video", "camera", "video_offset", "fixes", "columns", "gates", "laps", "truth",
               "variants", "sensors"}
PATH_KEYS = ("telemetry", "video", "camera", "fixes", "columns", "gates", "truth", "sensors")
MC_KEYS = {"seeds", "scenarios", "gates", "laps", "variants", "fixes", "sensors", "sim_noise"}
SIM_NOISE = ("specs", "scenario")  # pipeline.stages.monte_carlo.run_race
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
MAX_RACES = 10_000


@dataclass(frozen=True)
class MonteCarlo:
    seeds: tuple[int, ...]
    scenarios: dict[str, Path | None]  # name -> scenario file (None: the default scenario)
    gates: Path | None = None
    laps: int | None = None
    variants: tuple[str, ...] | None = None
    fixes: str = "truth"
    sensors: Path | None = None
    sim_noise: str = "specs"


@dataclass(frozen=True)
class Manifest:
    source: Path
    flights: list[dict] = field(default_factory=list)  # keys of FLIGHT_KEYS, paths resolved
    monte_carlo: MonteCarlo | None = None


def _resolve(base: Path, value) -> Path:
    p = Path(str(value)).expanduser()
    return p if p.is_absolute() else base / p


def _flight(src: Path, i: int, row: dict) -> dict:
    where = f"{src}: flight {i + 1}"
    if not isinstance(row, dict):
        raise RacepathError(f"{where}: must be a mapping of keys")
    row = {k: v for k, v in row.items() if not (isinstance(v, float) and v != v)}  # empty CSV cells
    unknown = sorted(set(map(str, row)) - FLIGHT_KEYS)
    if unknown:
        raise RacepathError(f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(FLIGHT_KEYS))})")
    for key in ("name", "telemetry"):
        if key not in row or row[key] in (None, ""):
            raise RacepathError(f"{where}: '{key}' is required")
    name = str(row["name"])
    if not NAME.match(name):
        raise RacepathError(f"{where}: name {name[:40]!r} must be letters, digits, '-', '_' or '.' (a folder name)")
    out = {"name": name}
    for key in PATH_KEYS:
        if row.get(key) not in (None, ""):
            out[key] = _resolve(src.parent, row[key])
    if row.get("video_offset") not in (None, ""):
        v = row["video_offset"]
        if str(v).strip().lower() == "auto":
            out["video_offset"] = "auto"
        else:
            try:
                out["video_offset"] = float(v)
            except (TypeError, ValueError):
                raise RacepathError(f"{where} ({name}): video_offset must be seconds or 'auto', got {v!r}") from None
            if out["video_offset"] != out["video_offset"] or abs(out["video_offset"]) == float("inf"):
                raise RacepathError(f"{where} ({name}): video_offset must be finite")
    if row.get("laps") not in (None, ""):
        out["laps"] = _int(row["laps"], f"{where} ({name}): laps", 1, 50)
    if row.get("variants") not in (None, ""):
        v = row["variants"]
        out["variants"] = tuple(v.split()) if isinstance(v, str) else tuple(map(str, v))
    return out


def _int(value, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value) or not lo <= value <= hi:
        raise RacepathError(f"{where} must be a whole number in {lo}..{hi}, got {value!r}")
    return int(value)


def _monte_carlo(src: Path, data) -> MonteCarlo:
    where = f"{src}: monte_carlo"
    if not isinstance(data, dict):
        raise RacepathError(f"{where}: must be a mapping")
    unknown = sorted(set(map(str, data)) - MC_KEYS)
    if unknown:
        raise RacepathError(f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(MC_KEYS))})")
    seeds = data.get("seeds")
    if isinstance(seeds, dict):
        if set(seeds) - {"from", "count"} or "count" not in seeds:
            raise RacepathError(f"{where}.seeds: give a list or {{from: N, count: M}}")
        first = _int(seeds.get("from", 1), f"{where}.seeds.from", 0, 2**31)
        seeds = tuple(range(first, first + _int(seeds["count"], f"{where}.seeds.count", 1, MAX_RACES)))
    elif isinstance(seeds, list) and seeds:
        seeds = tuple(_int(s, f"{where}.seeds[{i}]", 0, 2**31) for i, s in enumerate(seeds))
    else:
        raise RacepathError(f"{where}.seeds: a list of seeds or {{from: N, count: M}} is required")
    scen = data.get("scenarios", {"default": None})
    if not isinstance(scen, dict) or not scen:
        raise RacepathError(f"{where}.scenarios: a mapping name -> scenario file (null: the default)")
    scenarios = {}
    for name, path in scen.items():
        if not NAME.match(str(name)):
            raise RacepathError(f"{where}.scenarios: name {str(name)[:40]!r} must be a folder name")
        scenarios[str(name)] = None if path is None else _resolve(src.parent, path)
    if len(seeds) * len(scenarios) > MAX_RACES:
        raise RacepathError(f"{where}: {len(seeds) * len(scenarios)} races, at most {MAX_RACES}")
    fixes = str(data.get("fixes", "truth"))
    if fixes not in ("truth", "none"):
        raise RacepathError(f"{where}.fixes: 'truth' or 'none', got {fixes!r}")
    sim_noise = data.get("sim_noise", SIM_NOISE[0])
    if sim_noise not in SIM_NOISE:
        raise RacepathError(f"{where}.sim_noise: {' or '.join(map(repr, SIM_NOISE))}, got {brief(sim_noise)}")
    variants = data.get("variants")
    return MonteCarlo(seeds, scenarios,
                      gates=_resolve(src.parent, data["gates"]) if data.get("gates") else None,
                      laps=_int(data["laps"], f"{where}.laps", 1, 10) if data.get("laps") is not None else None,
                      variants=tuple(map(str, variants)) if variants else None, fixes=fixes,
                      sensors=_resolve(src.parent, data["sensors"]) if data.get("sensors") else None,
                      sim_noise=sim_noise)


def read_manifest(path: str | Path) -> Manifest:
    path = Path(path)
    if path.suffix.lower() == ".csv":
        try:
            rows = pd.read_csv(path, dtype=str, keep_default_na=False).to_dict("records")
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise RacepathError(f"{path}: not a readable CSV manifest: {exc}") from None
        rows = [{k: v for k, v in r.items() if v != ""} for r in rows]
        for r in rows:
            if "laps" in r:
                try:
                    r["laps"] = float(r["laps"])
                except ValueError:
                    pass
        data = {"flights": rows}
    else:
        data = read_yaml(path)
    if not isinstance(data, dict) or not (set(data) & {"flights", "monte_carlo"}):
        raise RacepathError(f"{path}: a manifest needs 'flights' (a list) or 'monte_carlo' (a mapping)")
    unknown = sorted(set(map(str, data)) - {"flights", "monte_carlo"})
    if unknown:
        raise RacepathError(f"{path}: unknown key(s) {', '.join(unknown)} (known: flights, monte_carlo)")
    flights_in = data.get("flights") or []
    if not isinstance(flights_in, list):
        raise RacepathError(f"{path}: 'flights' must be a list")
    flights = [_flight(path, i, r) for i, r in enumerate(flights_in)]
    names = [f["name"] for f in flights]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise RacepathError(f"{path}: flight name(s) given twice: {', '.join(dup)}")
    mc = _monte_carlo(path, data["monte_carlo"]) if data.get("monte_carlo") is not None else None
    return Manifest(path, flights, mc)
