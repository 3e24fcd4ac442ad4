"""Independent check: Smoother 4 (factor graph) against Smoother 3 (two-filter IMM) on every fault case
of bench_faults.py (docs/graph.md, "Independent check").

Same races as bench_faults (1 lap of the default track, no jamming window, one injected fault at a seeded
time; camera fixes = the true passages with the vision stage's measured errors), both without and with the
camera fixes.  Per seed, fault and pair: horizontal RMSE (whole race, inside the fault), 0.99-ellipse
coverage, and "disagree": the share of 10 Hz samples where the two paths differ beyond the 0.99 bound of
P_3 + P_4, with "s4_closer": there, the share where Smoother 4 is the closer to truth; each variant's run
time (``s3_runtime_s``: the forward and backward filters and the fusion; ``s4_runtime_s``: the graph).

    python bench/bench_graph_check.py [--seeds 1 .. 5] [--faults ...] [--csv out.csv]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_faults import FAULTS, fault_window, run_seeds, scenario_for, scores, truth_fixes  # noqa: E402
from bench_graph import disagreement  # noqa: E402

from pipeline.io.sensor_specs import SensorSpecs  # noqa: E402
from pipeline.io.telemetry import telemetry_from_frame  # noqa: E402
from pipeline.io.track import default_track_path, load_track  # noqa: E402
from pipeline.sim.race import simulate_race  # noqa: E402
from pipeline.stages import estimate  # noqa: E402
from pipeline.stages.job import truth_from_race  # noqa: E402
from pipeline.stages.results import VARIANT_BY_KEY  # noqa: E402

PAIRS = (("smoother3", "smoother4"), ("smoother3_g", "smoother4_g"))


def run_seed(seed, faults, track, specs):
    start = float(np.random.default_rng(5000 + seed).uniform(10.0, 18.0))  # bench_faults' fault time
    rows, t_end = [], np.inf
    for name in faults:
        race = simulate_race(track, scenario_for(name, start, t_end), seed=seed, laps=1)
        t_end = float(race.truth["time"].iloc[-1])
        tel = telemetry_from_frame(race.telemetry, track, f"seed {seed} {name}")
        problem = estimate.build_problem(tel, truth_fixes(race, track, np.random.default_rng(1000 + seed)), specs)
        keys = [k for p in PAIRS for k in p]
        t0 = time.perf_counter()
        est = estimate.run_variants(problem, [VARIANT_BY_KEY[k] for k in keys])
        window = fault_window(name, start, t_end)
        truth = truth_from_race(race)
        for s3, s4 in PAIRS:
            row = {"seed": seed, "fault": name, "pair": s4}
            for k, e in ((s3, est[s3]), (s4, est[s4])):
                sc = scores(e, race, window)
                tag = "s3" if k == s3 else "s4"
                row.update({f"{tag}_rmse": sc["rmse"], f"{tag}_rmse_in": sc["rmse_in"], f"{tag}_cov99": sc["cov99"],
                            f"{tag}_cov99_in": sc["cov99_in"], f"{tag}_runtime_s": e.runtime_s})
            d = disagreement(est[s3], est[s4], truth)
            row.update({"disagree": d["disagree"], "s4_closer": d["second_closer"],
                        "wall_s": time.perf_counter() - t0})
            rows.append(row)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(1, 6)))
    ap.add_argument("--faults", nargs="+", default=list(FAULTS), choices=list(FAULTS))
    ap.add_argument("--csv", default=None, help="append the per-seed rows to this CSV as they come")
    args = ap.parse_args(argv)
    track = load_track(default_track_path())
    specs = SensorSpecs()
    run_seeds(args.seeds, lambda seed: run_seed(seed, args.faults, track, specs), args.csv, "pair",
              f"seeds {args.seeds}: mean over seeds")


if __name__ == "__main__":
    main()
