"""Per-frame pylon bearings over simulated races with GPS jammed over a third of each lap.

For each seed: a 2-lap race on the default track whose GPS is unreliable (the simulator's jamming
model: 50-200 m slowly turning bias, extra noise, dropouts, outliers) from gate #4 to gate #7 of every
lap (3 of the 9 legs: a third of the lap); camera fixes at the true passages with the vision's errors
(pipeline.stages.monte_carlo.fixes_from_truth); pylon bearings drawn from the truth with the detector's
measured pixel noise (pipeline.sim.bearings).  Per variant: horizontal RMSE inside / outside the jammed
windows, the share of 10 Hz samples inside the 0.99 horizontal ellipse, the 3-D position NEES at 1 Hz
(averaged over the races: ANEES and its 99 % band chi2(3N)/N), the run time of the variant's filter
(and smoother) [s].  ``--every K``: bearings of every K-th frame only (the frame choice).

    nice -n 10 python bench/bench_bearings.py --seeds 1 .. 10 [--every 1] [--variants ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import reduce
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import chi2

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one

from pipeline.io.sensor_specs import SensorSpecs  # noqa: E402
from pipeline.io.telemetry import telemetry_from_frame  # noqa: E402
from pipeline.io.track import default_track_path, load_track  # noqa: E402
from pipeline.sim.bearings import bearings_from_truth  # noqa: E402
from pipeline.sim.race import simulate_race  # noqa: E402
from pipeline.sim.scenario import parse_scenario  # noqa: E402
from pipeline.stages import bearings as bstage  # noqa: E402
from pipeline.stages import estimate  # noqa: E402
from pipeline.stages.evaluate import in_windows  # noqa: E402
from pipeline.stages.job import truth_from_race  # noqa: E402
from pipeline.stages.monte_carlo import fixes_from_truth  # noqa: E402
from pipeline.stages.results import VARIANT_BY_KEY  # noqa: E402

JAM = {"gps": {"windows": [{"from_gate": "#4", "to_gate": "#7", "lap": 1},
                           {"from_gate": "#4", "to_gate": "#7", "lap": 2}]}}


def score(est, truth) -> dict:
    sel = (truth.time >= est.time[0]) & (truth.time <= est.time[-1])
    tt, tn = truth.time[sel][::5], truth.ned[sel][::5]
    d = est.position_at(tt) - tn
    P = est.P_pos_at(tt)
    dh = d[:, :2]
    cover = np.einsum("ki,kij,kj->k", dh, np.linalg.inv(P[:, :2, :2]), dh) <= chi2.ppf(0.99, 2)
    e2 = np.sum(dh**2, axis=1)
    inside = in_windows(tt, truth.windows)
    grid = np.arange(np.ceil(tt[0]), tt[-1], 1.0)
    dg = est.position_at(grid) - np.stack([np.interp(grid, truth.time, truth.ned[:, i]) for i in range(3)], axis=1)
    nees = np.einsum("ki,ki->k", dg, np.linalg.solve(est.P_pos_at(grid), dg[..., None])[..., 0])

    def rms(m):
        return float(np.sqrt(np.mean(e2[m]))) if m.any() else np.nan

    return {"rmse_in": rms(inside), "rmse_out": rms(~inside), "max_in": float(np.sqrt(e2[inside].max())),
            "cov99_in": float(cover[inside].mean()), "cov99_out": float(cover[~inside].mean()),
            "cov99_all": float(cover.mean()), "nees": nees, "nees_t": grid}


def run_seed(seed, track, variants, specs, every):
    race = simulate_race(track, parse_scenario(JAM), seed=seed, laps=2)
    tel = telemetry_from_frame(race.telemetry, track, f"seed {seed}")
    fixes = fixes_from_truth(race, np.random.default_rng([seed, 7]))
    table = bstage.choose_frames(bearings_from_truth(race, np.random.default_rng([seed, 11])), every)
    problem = estimate.build_problem(tel, fixes, specs, bearings=table, bearings_white=False)  # drawn white
    truth = truth_from_race(race)
    rows = []
    for key in variants:
        t0 = time.perf_counter()
        est = estimate.run_variants(problem, [VARIANT_BY_KEY[key]])[key]
        s = score(est, truth)
        rej = est.rejected.get("bearing", 0)
        rows.append({"seed": seed, "variant": key, "every": every, "bearings": len(table),
                     "bearing_rejected": rej, "runtime_s": time.perf_counter() - t0,
                     "duration_s": float(truth.time[-1] - truth.time[0]), **s})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", nargs="+", type=int, default=list(range(1, 11)))
    ap.add_argument("--every", type=int, nargs="+", default=[1])
    ap.add_argument("--variants", nargs="+", default=["smoother3_g", "smoother3_bg", "filter3_g", "filter3_bg"])
    ap.add_argument("--out", type=Path, default=None, help="CSV of the per-race rows")
    args = ap.parse_args(argv)
    track = load_track(default_track_path())
    specs = SensorSpecs()
    rows = []
    for every in args.every:
        for seed in args.seeds:
            r = run_seed(seed, track, args.variants, specs, every)
            rows += r
            print(pd.DataFrame(r).drop(columns=["nees", "nees_t"]).round(3).to_string(index=False), flush=True)
    df = pd.DataFrame(rows)
    if args.out:
        df.drop(columns=["nees", "nees_t"]).to_csv(args.out, index=False)
    summary = []
    for (every, key), g in df.groupby(["every", "variant"], sort=False):
        n = len(g)
        # ANEES over the races at each common second, and the share inside its 99 % band chi2(3N)/N
        t_common = reduce(np.intersect1d, [np.round(t, 6) for t in g["nees_t"]])
        stack = np.array([np.interp(t_common, t, v) for t, v in zip(g["nees_t"], g["nees"], strict=True)])
        anees = stack.mean(axis=0)
        lo, hi = chi2.ppf(0.005, 3 * n) / n, chi2.ppf(0.995, 3 * n) / n
        summary.append({"every": every, "variant": key, "races": n, "rmse_in": g["rmse_in"].mean(),
                        "rmse_in_max": g["rmse_in"].max(), "rmse_out": g["rmse_out"].mean(),
                        "cov99_in": g["cov99_in"].mean(), "cov99_out": g["cov99_out"].mean(),
                        "cov99_all": g["cov99_all"].mean(), "anees_mean": float(anees.mean()),
                        "anees_in_band": float(np.mean((anees >= lo) & (anees <= hi))),
                        "band": f"[{lo:.2f}, {hi:.2f}]", "runtime_s": g["runtime_s"].mean(),
                        "duration_s": g["duration_s"].mean(), "bearings": g["bearings"].mean(),
                        "rejected": g["bearing_rejected"].mean()})
    print("\nsummary (means over races)")
    print(pd.DataFrame(summary).round(3).to_string(index=False))


if __name__ == "__main__":
    main()
