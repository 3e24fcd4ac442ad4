"""Real-logger input variations through ``racepath run``: does each load, run and stay right?

docs/telemetry.md, "Measured: input variations".  One simulated 1-lap race (the default track,
no jammed window, seed 7) is turned into the files a real logger writes (other rates, latency,
jitter, rows per sensor, long format, gaps, time bases, units, missing sensors ...); each file
goes through the command line exactly as a user runs it::

    python -m pipeline.cli run --telemetry FILE [--columns MAP] --gates G --truth RACE --out DIR \
        --variants filter3 smoother4 --jobs 1

from the checkout given by ``--repo`` (default: this one), so that the same bench measures
another branch (``--repo /work/main``).  Per variation: exit status, the error line if any,
RMSE / 0.99 coverage against the truth for Filter 3 and Smoother 4, wall time and the peak
resident memory of the run.  Rate variations are simulated at that rate with the noise
*densities* of the default (same physics: per-sample sigma = density x sqrt(rate)).

    python bench/bench_field.py [--repo DIR] [--only NAME ...] [--csv out.csv] [--work DIR]
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

HERE = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(HERE))

from pipeline.io.race_folder import write_race  # noqa: E402
from pipeline.io.track import default_track_path, load_track  # noqa: E402
from pipeline.sim.race import simulate_race  # noqa: E402
from pipeline.sim.scenario import parse_scenario  # noqa: E402

SEED = 7
G = 9.80665
BASE = {"name": "field", "gps": {"windows": []}}
IMU_COLS = ["ax", "ay", "az", "p", "q", "r"]
SENSOR_COLS = {"imu": IMU_COLS, "ahrs": ["roll", "pitch", "yaw"], "baro": ["baro_alt"], "tas": ["tas"],
               "gps": ["gps_lat", "gps_lon", "gps_alt"]}


def scenario(**over) -> dict:
    s = yaml.safe_load(yaml.safe_dump(BASE))
    for key, value in over.items():
        section, name = key.split(".")
        s.setdefault(section, {})[name] = value
    return s


def rated(imu: float = 50.0, **over) -> dict:
    """A scenario with the IMU at ``imu`` Hz and the default noise densities (0.1 m/s^2, 3 mrad/s at 50 Hz)."""
    k = np.sqrt(imu / 50.0)
    truth = 500.0 if 500.0 % imu == 0 else 2000.0  # the truth's rate must be a whole multiple of the IMU's
    return scenario(**{"imu.rate": imu, "imu.accel_noise": 0.1 * k, "imu.gyro_noise": 0.003 * k,
                       "trajectory.rate": truth}, **over)


def simulate(folder: Path, scen: dict, laps: int = 1) -> Path:
    if not (folder / "telemetry.csv").is_file():
        race = simulate_race(load_track(default_track_path()), parse_scenario(scen), seed=SEED, laps=laps)
        write_race(race, folder)
    return folder


def copy_race(src: Path, dst: Path, shift: float = 0.0) -> Path:
    """A race folder copy with every time shifted by ``shift`` s (truth on the transformed log's clock)."""
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    for name in ("truth.parquet", "truth_highrate.parquet", "telemetry.parquet"):
        t = pd.read_parquet(dst / name)
        t["time"] = t["time"] + shift
        t.to_parquet(dst / name, index=False)
    p = pd.read_csv(dst / "passages.csv", dtype={"gate_id": str})
    p["time"] = p["time"] + shift
    p.to_csv(dst / "passages.csv", index=False)
    return dst


def sensor_rows(frame: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Each sensor's own samples (time + its columns)."""
    out = {}
    for s, cols in SENSOR_COLS.items():
        cols = [c for c in cols if c in frame.columns]
        m = frame[cols].notna().all(axis=1)
        out[s] = frame.loc[m, ["time", *cols]].reset_index(drop=True)
    return out


def merge_rows(parts: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Wide NaN-padded table, one row per distinct stamp."""
    frame = pd.concat([p.set_index("time") for p in parts.values()], axis=1).sort_index()
    return frame.reset_index().rename(columns={"index": "time"})


# ---- the variations: name -> (frame, race_dir) -> (frame, column map | None, truth shift) ----------------


def v_gps_latency(f):
    parts = sensor_rows(f)
    parts["gps"]["time"] += 0.2  # stamped on arrival, 200 ms after the fix
    return merge_rows(parts), None, 0.0


def v_baro_offset(f):
    f = f.copy()
    f["baro_alt"] += 46.0  # a baro zero set 46 m off (the offset a baro in ft shows at 20 m)
    return f, None, 0.0


def v_held(f):
    """Every row filled: each sensor's last sample repeated until its next (a sample-and-hold logger)."""
    imu = f["ax"].notna()
    return f.ffill()[imu].reset_index(drop=True), None, 0.0


def v_jitter(f):
    rng = np.random.default_rng(1)
    f = f.copy()
    f["time"] = f["time"] + rng.normal(0.0, 1e-3, len(f))  # 1 ms logger stamp jitter
    return f.sort_values("time", kind="stable"), None, 0.0


def v_unsorted(f):
    f = f.copy()
    rng = np.random.default_rng(2)
    idx = np.arange(len(f))
    k = rng.choice(len(f) - 1, len(f) // 50, replace=False)  # 2 % of rows swapped with the next one
    idx[k], idx[k + 1] = idx[k + 1], idx[k]
    return f.iloc[idx], None, 0.0


def v_rows_per_sensor(f):
    """One row per sensor message: same stamp on several rows (IMU row, AHRS row, baro row, ...)."""
    parts = sensor_rows(f)
    return pd.concat(parts.values(), ignore_index=True).sort_values("time", kind="stable"), None, 0.0


def v_dup_rows(f):
    rng = np.random.default_rng(3)
    k = rng.choice(len(f), len(f) // 100, replace=False)
    return pd.concat([f, f.iloc[k]]).sort_values("time", kind="stable"), None, 0.0


def v_long(f):
    """Long (tidy) format: one row per (time, channel, value)."""
    long = f.melt(id_vars="time", var_name="channel", value_name="value").dropna()
    return long.sort_values("time", kind="stable"), None, 0.0


def v_gaps(f):
    t = f["time"]
    drop = ((t > 10.0) & (t < 10.5)) | ((t > 20.0) & (t < 22.0)) | ((t > 27.0) & (t < 32.0))
    return f[~drop], None, 0.0


def v_short(f):
    return f[f["time"] <= 20.0], None, 0.0


def v_epoch(f):
    f = f.copy()
    f["time"] += 1.7e9
    return f, None, 1.7e9


def v_gps_week(f):
    f = f.copy()
    f["time"] += 4 * 86400 + 12345.6  # GPS week seconds (Thursday afternoon)
    return f, None, 4 * 86400 + 12345.6


def v_ms_map(f):
    f = f.copy()
    f["time"] = np.round(f["time"] * 1e3, 6)
    return f, {"columns": {"time": {"column": "time", "unit": "ms"}}}, 0.0


def v_ms_nomap(f):
    f = f.copy()
    f["time"] = np.round(f["time"] * 1e3, 6)
    return f, None, 0.0


def v_latlon_rad_map(f):
    f = f.copy()
    f[["gps_lat", "gps_lon"]] = np.radians(f[["gps_lat", "gps_lon"]])
    return f, {"columns": {"gps_lat": {"column": "gps_lat", "unit": "rad"},
                           "gps_lon": {"column": "gps_lon", "unit": "rad"}}}, 0.0


def v_latlon_rad(f):
    return v_latlon_rad_map(f)[0], None, 0.0


def v_baro_msl(f):
    f = f.copy()
    f["baro_alt"] += 250.0  # above sea level, the origin 250 m lower than the airfield
    return f, None, 0.0


def v_heading360(f):
    f = f.copy()
    f["yaw"] = np.mod(f["yaw"], 2 * np.pi)
    return f, None, 0.0


def v_euler_deg_map(f):
    f = f.copy()
    f[["roll", "pitch", "yaw"]] = np.degrees(f[["roll", "pitch", "yaw"]])
    return f, {"columns": {c: {"column": c, "unit": "deg"} for c in ("roll", "pitch", "yaw")}}, 0.0


def v_euler_deg(f):
    return v_euler_deg_map(f)[0], None, 0.0


def v_no_tas(f):
    return f.drop(columns=["tas"]), None, 0.0


def v_no_baro(f):
    return f.drop(columns=["baro_alt"]), None, 0.0


def v_no_ahrs(f):
    return f.drop(columns=["roll", "pitch", "yaw"]), None, 0.0


def v_no_gps_alt(f):
    return f.drop(columns=["gps_alt"]), None, 0.0


def v_sats_hdop(f):
    f = f.copy()
    g = f["gps_lat"].notna()
    f.loc[g, "gps_sats"] = 12.0
    f.loc[g, "gps_hdop"] = 0.8
    return f, None, 0.0


def v_accel_g(f):
    f = f.copy()
    f[["ax", "ay", "az"]] /= G
    return f, None, 0.0


def v_rates_deg(f):
    f = f.copy()
    f[["p", "q", "r"]] = np.degrees(f[["p", "q", "r"]])
    return f, None, 0.0


def v_tas_kt(f):
    f = f.copy()
    f["tas"] *= 3600.0 / 1852.0
    return f, None, 0.0


def v_baro_ft(f):
    f = f.copy()
    f["baro_alt"] /= 0.3048
    return f, None, 0.0


TRANSFORMS = {
    "gps_latency_200ms": v_gps_latency, "jitter_1ms": v_jitter, "unsorted_2pct": v_unsorted,
    "gps_latency_200ms_spec": v_gps_latency, "baro_offset_46m": v_baro_offset,
    "rows_per_sensor": v_rows_per_sensor, "sample_and_hold": v_held, "duplicate_rows_1pct": v_dup_rows,
    "long_format": v_long,
    "gaps_0.5_2_5s": v_gaps, "short_20s": v_short, "time_epoch": v_epoch, "time_gps_week": v_gps_week,
    "time_ms_map": v_ms_map, "time_ms_nomap": v_ms_nomap, "latlon_rad_map": v_latlon_rad_map,
    "latlon_rad_nomap": v_latlon_rad, "baro_msl_250m": v_baro_msl, "heading_0_360": v_heading360,
    "euler_deg_map": v_euler_deg_map, "euler_deg_nomap": v_euler_deg, "no_tas": v_no_tas,
    "no_baro": v_no_baro, "no_ahrs": v_no_ahrs, "no_gps_alt": v_no_gps_alt, "gps_sats_hdop": v_sats_hdop,
    "accel_in_g": v_accel_g, "rates_in_deg_s": v_rates_deg, "tas_in_kt": v_tas_kt, "baro_in_ft": v_baro_ft,
}
SIMULATED = {
    "base": rated(50), "imu_100": rated(100), "imu_200": rated(200), "imu_400": rated(400),
    "gps_1hz": rated(50, **{"gps.rate": 1.0}), "gps_10hz": rated(50, **{"gps.rate": 10.0}),
    "imu_200_ahrs_25": rated(200, **{"ahrs.rate": 25.0}),
}

SPECS = {"gps_latency_200ms_spec": {"gps_latency": 0.2}}  # variation -> sensor specs given with --sensors

RESULT = re.compile(r"^\s+(Filter 3|Smoother 4)\s+([-\d.na]+)\s+([\d.na]+) %", re.M)


def run_cli(repo: Path, tel: Path, race: Path, out: Path, column_map: Path | None, specs: Path | None = None) -> dict:
    cmd = [sys.executable, "-m", "pipeline.cli", "run", "--telemetry", str(tel), "--gates", str(race / "gates.yaml"),
           "--truth", str(race), "--out", str(out), "--variants", "filter3", "smoother4", "--jobs", "1"]
    if column_map is not None:
        cmd += ["--columns", str(column_map)]
    if specs is not None:
        cmd += ["--sensors", str(specs)]
    t0 = time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-f", "PEAK_KB %M", "nice", "-n", "10", *cmd], cwd=repo,
                       capture_output=True, text=True, timeout=3600)
    wall = time.perf_counter() - t0
    peak = re.findall(r"PEAK_KB (\d+)", p.stderr)
    row = {"rc": p.returncode, "wall_s": round(wall, 1), "peak_MB": round(int(peak[-1]) / 1024) if peak else None}
    for name, rmse, cov in RESULT.findall(p.stdout):
        key = "f3" if name == "Filter 3" else "s4"
        row[f"{key}_rmse"], row[f"{key}_cov"] = rmse, cov
    if p.returncode:
        ours = [ln for ln in p.stderr.strip().splitlines() if not ln.startswith(("PEAK_KB", "Command exited"))]
        lines = [ln for ln in ours if ln.strip()]
        row["error"] = lines[-1][:300] if lines else "(no message)"
        row["traceback"] = "Traceback" in p.stderr
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", default=str(HERE), help="checkout whose code runs (cwd of the CLI)")
    ap.add_argument("--work", default="/tmp/bench_field", help="scratch folder (races are kept and reused)")
    ap.add_argument("--only", nargs="+", default=None)
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    names = list(SIMULATED) + list(TRANSFORMS)
    rows = []
    for name in args.only or names:
        if name in SIMULATED:
            race = simulate(work / f"race_{name}", SIMULATED[name])
            tel, column_map = race / "telemetry.csv", None
        else:
            base = simulate(work / "race_base", SIMULATED["base"])
            frame, cmap, shift = TRANSFORMS[name](pd.read_csv(base / "telemetry.csv"))
            race = copy_race(base, work / f"race_{name}", shift) if shift else base
            tel = work / f"{name}.csv"
            frame.to_csv(tel, index=False)
            column_map = None
            if cmap is not None:
                column_map = work / f"{name}.yaml"
                column_map.write_text(yaml.safe_dump(cmap))
        out = work / f"out_{name}"
        if out.exists():
            shutil.rmtree(out)
        specs = None
        if name in SPECS:
            specs = work / f"{name}_specs.yaml"
            specs.write_text(yaml.safe_dump(SPECS[name]))
        row = {"variation": name, **run_cli(Path(args.repo), tel, race, out, column_map, specs)}
        rows.append(row)
        print(row, flush=True)
    table = pd.DataFrame(rows)
    print(table.to_markdown(index=False))
    if args.csv:
        table.to_csv(args.csv, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
