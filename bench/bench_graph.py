"""Smoother 4 + G against Smoother 3 + G on simulated races with GPS faults (docs/graph.md, "Measured").

For each seed and fault kind: simulate the race with clean GPS (no jamming window) and with one
fault of the scenario's ``gps.faults`` (pipeline.sim.faults) at a seeded random time (its direction
drawn by the simulator's own fault stream; every other sample of the race is the clean one's),
build the problem with the default sensor specs and camera fixes from the true passages (the
vision stage's typical covariance, as bench_consistency.py), run the variants and score against
truth at 10 Hz: horizontal RMSE inside the fault, in the 10 s after it and over the whole path,
0.99-ellipse coverage (whole path, inside the fault), run time.  Kind "jam" is the paper-like
scenario's own jamming windows (50-200 m slowly varying biases, outliers, dropouts), no injection.

    python bench/bench_graph.py [--seeds 1 .. 10] [--kinds outlier step ramp dropout frozen jam]
                                [--variants smoother3_g smoother4_g] [--kernels gm] [--offsets]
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
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_consistency import truth_fixes  # noqa: E402

from estimation.graph.smoother import GraphConfig  # noqa: E402
from pipeline.io.sensor_specs import SensorSpecs  # noqa: E402
from pipeline.io.telemetry import telemetry_from_frame  # noqa: E402
from pipeline.io.track import default_track_path, load_track  # noqa: E402
from pipeline.sim.faults import KINDS  # noqa: E402
from pipeline.sim.race import simulate_race  # noqa: E402
from pipeline.sim.scenario import parse_scenario  # noqa: E402
from pipeline.stages import estimate, graph_variant  # noqa: E402
from pipeline.stages.evaluate import in_windows  # noqa: E402
from pipeline.stages.job import truth_from_race  # noqa: E402
from pipeline.stages.results import VARIANT_BY_KEY  # noqa: E402

AFTER = 10.0  # s scored after a fault ends
OUTLIER_M, STEP_M, RAMP_M = 2000.0, 100.0, 141.0  # m: the fault sizes
FAULT_S, RAMP_S = 10.0, 3.0


def fault_for(kind: str, seed: int, duration: float) -> dict:
    """One ``gps.faults`` entry of the scenario (docs/scenario.md) at a seeded random time."""
    rng = np.random.default_rng(seed)
    start = float(rng.uniform(15.0, duration - FAULT_S - AFTER - 5.0))
    if kind == "outlier":
        return {"kind": kind, "time": start, "magnitude": OUTLIER_M}
    size = {"step": STEP_M, "ramp": RAMP_M}.get(kind, 0.0)
    return {"kind": kind, "start": start, "end": start + FAULT_S, "magnitude": size, "ramp": RAMP_S}


def score(est, truth, windows, fault):
    sel = (truth.time >= est.time[0]) & (truth.time <= est.time[-1])
    tt, tn = truth.time[sel][::5], truth.ned[sel][::5]
    d = est.position_at(tt)[:, :2] - tn[:, :2]
    P = est.P_pos_at(tt)[:, :2, :2]
    cover = np.einsum("ki,kij,kj->k", d, np.linalg.inv(P), d) <= chi2.ppf(0.99, 2)
    e2 = np.sum(d**2, axis=1)
    inside = in_windows(tt, windows)
    if fault is not None and fault[0] == fault[1]:  # an outlier: the second around it
        inside = np.abs(tt - fault[0]) <= 1.0
    after = np.zeros_like(inside)
    for _, end in windows:
        after |= (tt > end) & (tt <= end + AFTER)

    def rms(m):
        return float(np.sqrt(np.mean(e2[m]))) if m.any() else np.nan

    return {"rmse_in": rms(inside), "rmse_after": rms(after), "rmse_all": rms(np.ones_like(inside)),
            "max_in": float(np.sqrt(e2[inside].max())) if inside.any() else np.nan,
            "cov99_all": float(cover.mean()), "cov99_in": float(cover[inside].mean()) if inside.any() else np.nan}


def run_case(seed, kind, track, variants, kernels, specs, graph_config=None):
    if kind == "jam":
        race = simulate_race(track, seed=seed, laps=2)
        table, fault = race.telemetry, None
    else:
        clean = simulate_race(track, parse_scenario({"gps": {"windows": []}}), seed=seed, laps=2)
        spec = fault_for(kind, 7919 * seed + len(kind), float(clean.telemetry["time"].iloc[-1]))
        race = simulate_race(track, parse_scenario({"gps": {"windows": [], "faults": [spec]}}), seed=seed, laps=2)
        hit = race.gps["time"][race.gps["fault"] != ""].to_numpy(float)  # the stamps the fault changed
        table, fault = race.telemetry, (float(hit.min()), float(hit.max()))
    tel = telemetry_from_frame(table, track, f"seed {seed} {kind}")
    problem = estimate.build_problem(tel, truth_fixes(race, track, np.random.default_rng(1000 + seed)), specs)
    truth = truth_from_race(race)
    windows = truth.windows if fault is None else [fault]
    rows, ests = [], {}
    for key in variants:
        v = VARIANT_BY_KEY[key]
        for kernel in (kernels if v.filter == graph_variant.GRAPH else [""]):
            t0 = time.perf_counter()
            if v.filter == graph_variant.GRAPH:
                est = graph_variant.to_estimate(v, graph_variant.run_graph(problem, v.camera, kernel=kernel,
                                                                                **(graph_config or {})), 0.0)
            else:
                est = estimate.run_variants(problem, [v])[key]
            rows.append({"seed": seed, "kind": kind, "variant": key + (f":{kernel}" if kernel else ""),
                         "runtime_s": time.perf_counter() - t0, **score(est, truth, windows, fault)})
            ests[rows[-1]["variant"]] = est
    if len(ests) == 2:  # the independent check: do the two disagree beyond their stated uncertainty?
        rows[-1].update(disagreement(*ests.values(), truth))
    return rows


def disagreement(a, b, truth):
    """Share of 10 Hz samples where the two paths differ beyond the 0.99 bound of P_a + P_b, and there
    the share where ``b`` (the second variant) is the closer to truth."""
    sel = (truth.time >= max(a.time[0], b.time[0])) & (truth.time <= min(a.time[-1], b.time[-1]))
    tt, tn = truth.time[sel][::5], truth.ned[sel][::5, :2]
    pa, pb = a.position_at(tt)[:, :2], b.position_at(tt)[:, :2]
    d = pa - pb
    S = a.P_pos_at(tt)[:, :2, :2] + b.P_pos_at(tt)[:, :2, :2]
    apart = np.einsum("ki,kij,kj->k", d, np.linalg.inv(S), d) > chi2.ppf(0.99, 2)
    closer = np.linalg.norm(pb - tn, axis=1) < np.linalg.norm(pa - tn, axis=1)
    return {"disagree": float(apart.mean()), "second_closer": float(closer[apart].mean()) if apart.any() else np.nan}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(1, 11)))
    ap.add_argument("--kinds", nargs="+", default=["outlier", "step", "ramp", "dropout", "frozen", "jam"],
                    choices=KINDS)  # "jam": the paper-like scenario's own jamming windows
    ap.add_argument("--variants", nargs="+", default=["smoother3_g", "smoother4_g"])
    ap.add_argument("--kernels", nargs="+", default=[GraphConfig().kernel])
    ap.add_argument("--offsets", action="store_true", help="GPS offset states (GraphConfig.gps_offsets)")
    ap.add_argument("--csv", help="write every row here")
    args = ap.parse_args(argv)
    track = load_track(default_track_path())
    specs = SensorSpecs()
    rows = []
    for kind in args.kinds:
        for s in args.seeds:
            cfg = {"gps_offsets": True} if args.offsets else {}
            rows += run_case(s, kind, track, args.variants, args.kernels, specs, cfg)
            print(pd.DataFrame(rows[-len(args.variants) * len(args.kernels):]).round(3).to_string(index=False,
                  header=len(rows) <= len(args.variants) * len(args.kernels)), flush=True)
    df = pd.DataFrame(rows)
    if args.csv:
        df.to_csv(args.csv, index=False)
    pd.set_option("display.width", 200)
    print("\nmean over seeds (rmse: mean of per-seed RMSE; coverage: mean share)")
    print(df.drop(columns="seed").groupby(["kind", "variant"], sort=False).mean().round(3).to_string())


if __name__ == "__main__":
    main()
