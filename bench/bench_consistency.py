"""Statistical honesty of the filters against truth on simulated races.

docs/estimation.md, "Tuning from the sensor specs".

For each seed: simulate the paper-like race (2 laps), build the problem with the given sensor specs,
run Filter 1 / 3 and Smoother 1 / 3 without and with camera fixes, and print per variant:
0.99 horizontal-ellipse coverage (good GPS / jammed), horizontal NEES mean and the share inside
the two-sided 99 % chi-square(2) band, horizontal RMSE (good GPS / jammed); the 3-D position NEES
(3 dof, what the Monte Carlo ANEES averages) and its vertical part (1 dof); per sensor the mean NIS
of the filters' innovations (dof: AHRS 3, TAS 1, baro 1, GPS 2, camera 2; the IMM's are those of
its combined prediction, a two-component mixture, whose NIS is not chi-square: its GPS S holds
c_2 >= 0.04 of model 2's jamming-budget R).

Camera fixes are the TRUE passages (time, true CG north/east) perturbed with the vision stage's
typical covariance (along-track 0.3 m, lateral 1.0 m, 1 sigma), not the video: it keeps the bench short.

    python bench/bench_consistency.py [--seeds 1 2 3] [--specs paper|tuned] [--laps 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import chi2

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one

from pipeline.io.sensor_specs import SensorSpecs, load_specs
from pipeline.io.telemetry import telemetry_from_frame
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import simulate_race
from pipeline.stages import estimate
from pipeline.stages.evaluate import in_windows
from pipeline.stages.job import truth_from_race
from pipeline.stages.results import VARIANT_BY_KEY

KEYS = ["filter1", "filter3", "smoother1", "smoother3", "filter1_g", "filter3_g", "smoother1_g", "smoother3_g"]
SIG_ALONG, SIG_LAT = 0.3, 1.0  # m, the vision stage's typical camera-fix sigmas


def truth_fixes(race, track, rng) -> pd.DataFrame:
    """Camera fixes from the true passages with the vision's typical covariance (and noise drawn from it)."""
    truth = race.truth
    t = race.passages["time"].to_numpy(float)
    ne = np.column_stack([np.interp(t, truth["time"], truth[c]) for c in ("x_E", "y_E")])
    rows = []
    for k, gid in enumerate(race.passages["gate_id"].astype(str)):
        n = np.asarray(track.normal(gid), float)[:2]
        n = n / np.linalg.norm(n)
        r = np.array([-n[1], n[0]])
        cov = SIG_ALONG**2 * np.outer(n, n) + SIG_LAT**2 * np.outer(r, r)
        p = ne[k] + rng.multivariate_normal(np.zeros(2), cov)
        rows.append({"time": t[k], "north": p[0], "east": p[1], "cov_nn": cov[0, 0], "cov_ne": cov[0, 1],
                     "cov_ee": cov[1, 1]})
    return pd.DataFrame(rows)


def consistency(est, tt, tn, jam, windows=()):
    d3 = est.position_at(tt) - tn
    P3 = est.P_pos_at(tt)
    d, P = d3[:, :2], P3[:, :2, :2]
    nees = np.einsum("ki,kij,kj->k", d, np.linalg.inv(P), d)
    nees3 = np.einsum("ki,kij,kj->k", d3, np.linalg.inv(P3), d3)  # the Monte Carlo ANEES's 3-dof NEES
    nees_z = d3[:, 2] ** 2 / P3[:, 2, 2]
    lo, hi = chi2.ppf(0.005, 2), chi2.ppf(0.995, 2)
    cover = nees <= chi2.ppf(0.99, 2)
    e2 = np.sum(d**2, axis=1)
    out = {}
    for name, sel in (("good", ~jam), ("jam", jam)):
        out[f"cov99_{name}"] = float(np.mean(cover[sel]))
        out[f"nees_{name}"] = float(np.mean(nees[sel]))
        out[f"band_{name}"] = float(np.mean((nees[sel] >= lo) & (nees[sel] <= hi)))
        out[f"rmse_{name}"] = float(np.sqrt(np.mean(e2[sel])))
        out[f"nees3_{name}"] = float(np.mean(nees3[sel]))
        out[f"neesz_{name}"] = float(np.mean(nees_z[sel]))
    for name, inn in est.innovations.items():  # filters only (a smoother's estimate keeps no innovations)
        if len(inn.time):
            q = np.einsum("ki,ki->k", inn.nu, np.linalg.solve(inn.S, inn.nu[..., None])[..., 0])
            j = in_windows(inn.time, windows)
            for part, sel in (("good", ~j), ("jam", j)):
                out[f"nis_{name}_{part}"] = float(np.mean(q[sel])) if sel.any() else np.nan
    return out


def run_seed(seed, specs, laps, track, jobs=1):
    race = simulate_race(track, seed=seed, laps=laps)
    tel = telemetry_from_frame(race.telemetry, track, f"seed {seed}")
    fixes = truth_fixes(race, track, np.random.default_rng(1000 + seed))
    problem = estimate.build_problem(tel, fixes, specs)
    est = estimate.run_variants(problem, [VARIANT_BY_KEY[k] for k in KEYS], jobs=jobs)
    truth = truth_from_race(race)
    rows = []
    for key, e in est.items():
        sel = (truth.time >= e.time[0]) & (truth.time <= e.time[-1])
        tt, tn = truth.time[sel][::5], truth.ned[sel][::5]  # 10 Hz is plenty for rates and coverage
        jam = in_windows(tt, truth.windows)
        rows.append({"seed": seed, "variant": key, **consistency(e, tt, tn, jam, truth.windows)})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--specs", choices=["paper", "tuned"], default="tuned")
    ap.add_argument("--laps", type=int, default=2)
    ap.add_argument("--sensors", help="YAML of sensor specs overriding the tuned defaults")
    ap.add_argument("--jobs", type=int, default=1)
    args = ap.parse_args(argv)
    track = load_track(default_track_path())
    specs = load_specs(args.sensors)
    if args.specs == "paper":
        specs = paper_specs()
    elif specs.gps_jammed is None:
        specs = dataclasses.replace(specs, gps_jammed=250.0)  # the jamming budget beyond the paper's x100
    rows = []
    for s in args.seeds:
        rows += run_seed(s, specs, args.laps, track, args.jobs)
    df = pd.DataFrame(rows)
    pd.set_option("display.width", 200)
    print(df.round(3).to_string(index=False))
    print("\nmean over seeds")
    print(df.drop(columns="seed").groupby("variant", sort=False).mean().round(3).T.to_string())


def paper_specs():
    """The specs before the tuning (paper P0 = 5 Q2 for the biases, no AHRS turn model, baro 1.5 m, wind 3.5)."""
    fields = {f.name for f in dataclasses.fields(SensorSpecs)}
    before = {"accel_bias_turn_on": np.sqrt(5 * 4e-6), "gyro_bias_turn_on": np.sqrt(5 * 1e-10),
              "ahrs_turn_error": 0.0, "baro_offset": 0.0, "baro_drift": 0.0, "tas_wind": 3.5,
              "wind_time_constant": 0.0, "gps_jammed": 25.0}
    return SensorSpecs(**{k: v for k, v in before.items() if k in fields})


if __name__ == "__main__":
    main()
