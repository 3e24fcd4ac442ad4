"""GPS faults against truth: per fault type x variant, how the IMM filter and smoothers hold up.

docs/estimation.md, "GPS faults".  For each seed: a 1-lap race of the default track with no
jammed window and one injected fault (pipeline/sim/faults.py) starting at a random time in the
middle of the lap; telemetry only (no rendering).  Camera fixes are the TRUE passages with the
vision stage's measured errors (docs/vision.md: timing RMS 0.84-1.30 ms on whole races, so
sigma_t = 1.3 ms along the gate normal, times the closing speed; 1.0 m along the gate line).

Per fault x estimator variant, mean over seeds: RMSE over the race, inside the fault, from
5 s after its end to the end ("after"; none for ``step_100m_at_end``, a flight that ends inside
a 100 m step over its last 5 s), the 0.99-ellipse coverage over the race and inside the
fault, the largest displacement from the same seed's fault-free run ("moved", the outlier
figure; for an outlier also "moved_vs_drop", against the same race with that fix missing: what
the outlier itself did, beyond the loss of one good fix), and the IMM flag (P(model 2) > 0.5 at
the GPS stamps) precision / recall against the faulty stamps.

    python bench/bench_faults.py [--seeds 1 .. 10] [--profile robust|paper] [--faults step ramp ...]
                                 [--csv out.csv]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import chi2

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one

from pipeline.io.sensor_specs import SensorSpecs
from pipeline.io.telemetry import telemetry_from_frame
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import simulate_race
from pipeline.sim.scenario import parse_scenario
from pipeline.stages import estimate
from pipeline.stages.results import VARIANT_BY_KEY

KEYS = ["filter3", "smoother3", "filter3_g", "smoother3_g"]
SIG_TIME, SIG_LAT = 1.3e-3, 1.0  # s, m: the vision stage's measured passage timing error and lateral sigma
DURATION = 8.0  # s of each fault (an outlier is one fix)
RECOVERY = 5.0  # s after a fault ends before "after" is scored
FAULTS = {  # name: (kind, fault keys)
    "none": None,
    "outlier_2km": ("outlier", {"magnitude": 2000.0}),
    "outlier_300m": ("outlier", {"magnitude": 300.0}),
    "step_50m": ("step", {"magnitude": 50.0}),
    "step_150m": ("step", {"magnitude": 150.0}),
    "ramp_100m_3s": ("ramp", {"magnitude": 100.0, "ramp": 3.0}),
    "frozen": ("frozen", {}),
    "dropout": ("dropout", {}),
    "late_0.2s": ("late", {"delay": 0.2}),
    "late_0.5s": ("late", {"delay": 0.5}),
    "jam_40m_reported": ("jam", {"magnitude": 40.0, "reported": True}),
    "jam_40m_silent": ("jam", {"magnitude": 40.0, "reported": False}),
    "step_100m_at_end": ("step", {"magnitude": 100.0}),  # the last END_JAM s of the flight: no "after"
}
END_JAM = 5.0  # s: a flight that ends inside a jammed window (the smoother's backward filter starts in it)


def truth_fixes(race, track, rng) -> pd.DataFrame:
    """Camera fixes at the true passages: along-track sigma = closing speed x SIG_TIME, lateral SIG_LAT."""
    truth = race.truth
    t = race.passages["time"].to_numpy(float)
    ne = np.column_stack([np.interp(t, truth["time"], truth[c]) for c in ("x_E", "y_E")])
    vel = race.trajectory.velocity(t)[:, :2]
    rows = []
    for k, gid in enumerate(race.passages["gate_id"].astype(str)):
        n = np.asarray(track.normal(gid), float)[:2]
        n = n / np.linalg.norm(n)
        r = np.array([-n[1], n[0]])
        along = abs(float(vel[k] @ n)) * SIG_TIME
        cov = along**2 * np.outer(n, n) + SIG_LAT**2 * np.outer(r, r)
        p = ne[k] + rng.multivariate_normal(np.zeros(2), cov)
        rows.append({"time": t[k], "north": p[0], "east": p[1], "cov_nn": cov[0, 0], "cov_ne": cov[0, 1],
                     "cov_ee": cov[1, 1]})
    return pd.DataFrame(rows)


def fault_window(name: str, start: float, t_end: float) -> tuple[float, float]:
    """(start, end) of the fault; an outlier is one instant, ``*_at_end`` the last END_JAM s (to t_end)."""
    if FAULTS[name] is None or FAULTS[name][0] == "outlier":
        return start, start
    if name.endswith("_at_end"):
        return t_end - END_JAM, t_end + 1.0
    return start, start + DURATION


def scenario_for(name: str, start: float, t_end: float = np.inf):
    spec = FAULTS[name]
    faults = []
    if spec is not None:
        kind, keys = spec
        f = {"kind": kind, **keys}
        if kind == "outlier":
            f["time"] = start
        else:
            f["start"], f["end"] = fault_window(name, start, t_end)
        faults.append(f)
    return parse_scenario({"gps": {"windows": [], "faults": faults}}, f"<bench {name}>")


def scores(est, race, window, clean=None, dropped=None) -> dict:
    tr = race.truth
    t = tr["time"].to_numpy(float)
    sel = (t >= est.time[0]) & (t <= est.time[-1])
    t = t[sel][::5]  # 10 Hz
    true = tr[["x_E", "y_E"]].to_numpy(float)[sel][::5]
    d = est.position_at(t)[:, :2] - true
    P = est.P_pos_at(t)[:, :2, :2]
    nees = np.einsum("ki,kij,kj->k", d, np.linalg.inv(P), d)
    cover = nees <= chi2.ppf(0.99, 2)
    e2 = np.sum(d**2, axis=1)
    start, end = window
    inside = (t >= start - 0.1) & (t <= end + 0.1)
    after = t >= end + RECOVERY
    out = {"rmse": float(np.sqrt(e2.mean())), "cov99": float(cover.mean()),
           "rmse_in": float(np.sqrt(e2[inside].mean())) if inside.any() else np.nan,
           "cov99_in": float(cover[inside].mean()) if inside.any() else np.nan,
           "rmse_after": float(np.sqrt(e2[after].mean())) if after.any() else np.nan,
           "max_err_after": float(np.sqrt(e2[after].max())) if after.any() else np.nan}
    if clean is not None:
        out["moved"] = float(np.max(np.linalg.norm(est.position_at(t)[:, :2] - clean.position_at(t)[:, :2], axis=1)))
    if dropped is not None:  # against the same race with the outlier's fix missing: what the outlier itself did
        out["moved_vs_drop"] = float(np.max(np.linalg.norm(est.position_at(t)[:, :2] - dropped.position_at(t)[:, :2],
                                                           axis=1)))
    if est.model_prob is not None:
        g = race.gps
        tg = g["time"].to_numpy(float)
        ok = np.isfinite(g["meas_north"].to_numpy(float)) & (tg >= est.time[0]) & (tg <= est.time[-1])
        flag = np.interp(tg[ok], est.time, est.model_prob[:, 1]) > 0.5
        bad = (g["fault"].to_numpy(str) != "")[ok]
        out["flag_precision"] = float((flag & bad).sum() / flag.sum()) if flag.sum() else np.nan
        out["flag_recall"] = float((flag & bad).sum() / bad.sum()) if bad.sum() else np.nan
        out["false_flags"] = int((flag & ~bad).sum())
    out["rejected_gps"] = int(est.rejected.get("gps", 0))
    return out


def _estimate(race, track, seed, specs, profile, name, drop_faulty=False):
    tel = race.telemetry
    if drop_faulty:  # the faulty fixes removed (NaN), as if the receiver had not output them
        t_bad = race.gps.loc[race.gps["fault"].to_numpy(str) != "", "time"].to_numpy(float)
        tel = tel.copy()
        tel.loc[np.isin(tel["time"].to_numpy(float), t_bad), ["gps_lat", "gps_lon", "gps_alt", "gps_sats",
                                                               "gps_hdop"]] = np.nan
    tel = telemetry_from_frame(tel, track, f"seed {seed} {name}")
    fixes = truth_fixes(race, track, np.random.default_rng(1000 + seed))
    problem = estimate.build_problem(tel, fixes, specs, profile)
    return estimate.run_variants(problem, [VARIANT_BY_KEY[k] for k in KEYS])


def run_seed(seed, faults, track, specs, profile, laps=1):
    rng = np.random.default_rng(5000 + seed)
    start = float(rng.uniform(10.0, 18.0))  # the fault starts inside the lap (1 lap ~ 38 s)
    rows, clean, t_end = [], None, np.inf
    for name in faults:
        race = simulate_race(track, scenario_for(name, start, t_end), seed=seed, laps=laps)
        t_end = float(race.truth["time"].iloc[-1])  # the same for every fault: faults change only the GPS
        est = _estimate(race, track, seed, specs, profile, name)
        if name == "none":
            clean = est
        dropped = None
        if FAULTS[name] is not None and FAULTS[name][0] == "outlier":
            dropped = _estimate(race, track, seed, specs, profile, name, drop_faulty=True)
        window = fault_window(name, start, t_end)
        for key, e in est.items():
            rows.append({"seed": seed, "fault": name, "variant": key,
                         **scores(e, race, window, None if clean is None or name == "none" else clean[key],
                                  None if dropped is None else dropped[key])})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(1, 11)))
    ap.add_argument("--profile", choices=list(estimate.PROFILES), default="robust")
    ap.add_argument("--faults", nargs="+", default=list(FAULTS), choices=list(FAULTS))
    ap.add_argument("--csv", default=None, help="append the per-seed rows to this CSV as they come")
    args = ap.parse_args(argv)
    faults = ["none"] + [f for f in args.faults if f != "none"]  # the clean run first: "moved" needs it
    track = load_track(default_track_path())
    specs = SensorSpecs()
    run_seeds(args.seeds, lambda seed: run_seed(seed, faults, track, specs, args.profile), args.csv, "variant",
              f"profile {args.profile}, seeds {args.seeds}: mean over seeds")


def run_seeds(seeds, run, csv, by: str, title: str) -> None:
    """``run(seed)`` -> rows for every seed (appended to ``csv`` as they come), then the mean over seeds per
    fault and ``by``."""
    rows = []
    for s in seeds:
        t0 = time.perf_counter()
        new = run(s)
        rows += new
        if csv:
            pd.DataFrame(new).to_csv(csv, mode="a", header=not Path(csv).exists(), index=False)
        print(f"seed {s} done in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    df = pd.DataFrame(rows)
    pd.set_option("display.width", 250)
    pd.set_option("display.max_rows", 500)
    print(title)
    print(df.drop(columns="seed").groupby(["fault", by], sort=False).mean().round(3).to_string())


if __name__ == "__main__":
    main()
