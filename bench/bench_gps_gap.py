"""Dead reckoning through a GPS gap: the filters' predicted position sigma against their real error.

docs/estimation.md, "Dead-reckoning growth".  For each seed: a race (``--laps``, no jammed window) of the
default track or ``--gates``, one GPS dropout of ``--gap`` s starting at a random time after 12 s,
telemetry only (no camera fixes).  The forward filters are causal, so one gap of 30 s gives the 10 s and
20 s gaps too: at ``--at`` s into it, per filter, the rms over seeds of the real horizontal error
|e| and of the predicted horizontal sigma sqrt(trace P_NE), their ratio (> 1: conservative, the
sigma overstates the error), and the mean horizontal NEES e' P^-1 e (2 if honest).

The simulator's IMU has no scale-factor or cross-axis error (pipeline/sim/sensors.py); the filters
budget for them at the specs (``accel_scale_error``, ``gyro_scale_error``).  ``--scale`` draws them per
seed at the specs (tests/support/gap_flight.py, ``with_scale_errors``), so that the real error contains
what the filter budgets for.

    python bench/bench_gps_gap.py [--gates gates.yaml] [--seeds 1 .. 10] [--gap 30] [--at 10 20 30]
                                  [--variants filter1 filter3] [--scale] [--csv out.csv]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one

from pipeline.io.sensor_specs import SensorSpecs, load_specs
from pipeline.io.telemetry import telemetry_from_frame
from pipeline.io.track import default_track_path, load_track
from pipeline.stages import estimate
from pipeline.stages.results import VARIANT_BY_KEY
from tests.support.gap_flight import gap_errors, gap_race, with_scale_errors


def gap_rows(est, race, start: float, at) -> list[dict]:
    """Per time ``start + a``: horizontal error, predicted sigma sqrt(trace P_NE), NEES."""
    err, sigma, nees = gap_errors(est, race, start + np.asarray(at, float))
    return [{"at": float(a), "err": float(err[k]), "sigma": float(sigma[k]), "nees": float(nees[k])}
            for k, a in enumerate(at)]


def run_seed(seed, track, specs, profile, gap, at, keys, laps, scale=False):
    race, start = gap_race(track, seed, gap, laps)
    frame = with_scale_errors(race.telemetry, seed) if scale else race.telemetry
    tel = telemetry_from_frame(frame, track, f"seed {seed} gap")
    problem = estimate.build_problem(tel, None, specs, profile)
    est = estimate.run_variants(problem, [VARIANT_BY_KEY[k] for k in keys])
    return [{"seed": seed, "variant": k, **r} for k, e in est.items() for r in gap_rows(e, race, start, at)]


def summary(df: pd.DataFrame) -> pd.DataFrame:
    g = df.groupby(["variant", "at"], sort=False)
    out = pd.DataFrame({"rms_err": g["err"].apply(lambda x: np.sqrt(np.mean(x**2))),
                        "max_err": g["err"].max(),
                        "rms_sigma": g["sigma"].apply(lambda x: np.sqrt(np.mean(x**2))),
                        "nees": g["nees"].mean()})
    out["sigma/err"] = out["rms_sigma"] / out["rms_err"]
    return out.round(2)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--gates", default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(1, 11)))
    ap.add_argument("--gap", type=float, default=30.0)
    ap.add_argument("--at", type=float, nargs="+", default=[10.0, 20.0, 30.0])
    ap.add_argument("--laps", type=int, default=2)
    ap.add_argument("--profile", choices=list(estimate.PROFILES), default="robust")
    ap.add_argument("--variants", nargs="+", default=["filter1", "filter3"])
    ap.add_argument("--sensors", default=None, help="sensor specs YAML (default: the built-in specs)")
    ap.add_argument("--scale", action="store_true", help="IMU scale and cross-axis errors at the specs (module doc)")
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    track = load_track(args.gates or default_track_path())
    specs = load_specs(args.sensors) if args.sensors else SensorSpecs()
    rows = []
    for s in args.seeds:
        t0 = time.process_time()
        rows += run_seed(s, track, specs, args.profile, args.gap, args.at, args.variants, args.laps,
                        args.scale)
        print(f"seed {s}: {time.process_time() - t0:.0f} s CPU", file=sys.stderr, flush=True)
    df = pd.DataFrame(rows)
    if args.csv:
        df.to_csv(args.csv, index=False)
    pd.set_option("display.width", 200)
    print(f"track {args.gates or 'default'}, seeds {args.seeds}, gap {args.gap:g} s, profile {args.profile}"
          f"{', IMU scale errors at the specs' if args.scale else ''}")
    print(summary(df).to_string())


if __name__ == "__main__":
    main()
