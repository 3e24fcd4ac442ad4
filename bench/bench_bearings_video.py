"""Pylon bearings end to end from rendered video: the vision stage's bearings and fixes into the variants.

For each clip (a folder with clip.mp4 + clip.json pointing at its race folder): the telemetry-guided vision
stage (as `racepath run` runs it) gives the camera fixes and the bearings table; the race's telemetry, the
fixes and the bearings go through ``build_problem`` (rolling shutter carried with the gyro) and the variants.
Scored against the simulator's truth on the seconds the clip covers only (the bearings and fixes exist only
there): horizontal RMSE [m] in the clip, in its jammed part, in its clean part, and the share of 10 Hz
samples inside the 0.99 horizontal ellipse; bearings and how many the gate rejected (forward / backward).

    nice -n 10 python bench/bench_bearings_video.py /work/vclips/clips/solid-noon-pinhole [...] [--variants ...]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import chi2

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one

from pipeline.io.race_folder import load_race  # noqa: E402
from pipeline.io.sensor_specs import SensorSpecs  # noqa: E402
from pipeline.io.telemetry import load_telemetry  # noqa: E402
from pipeline.stages import estimate  # noqa: E402
from pipeline.stages.evaluate import in_windows  # noqa: E402
from pipeline.stages.job import truth_from_race  # noqa: E402
from pipeline.stages.results import VARIANT_BY_KEY  # noqa: E402
from pipeline.stages.vision import run_vision_stage  # noqa: E402


def score(est, truth, t0, t1) -> dict:
    sel = (truth.time >= max(t0, est.time[0])) & (truth.time <= min(t1, est.time[-1]))
    tt, tn = truth.time[sel][::5], truth.ned[sel][::5]
    dh = (est.position_at(tt) - tn)[:, :2]
    P = est.P_pos_at(tt)[:, :2, :2]
    cover = np.einsum("ki,kij,kj->k", dh, np.linalg.inv(P), dh) <= chi2.ppf(0.99, 2)
    e2 = np.sum(dh**2, axis=1)
    jam = in_windows(tt, truth.windows)

    def rms(m):
        return round(float(np.sqrt(np.mean(e2[m]))), 2) if m.any() else np.nan

    return {"clip_rmse": rms(np.ones_like(jam)), "jam_rmse": rms(jam), "clean_rmse": rms(~jam),
            "cov99": round(float(cover.mean()), 3), "jam_s": round(float(jam.mean() * (tt[-1] - tt[0])), 1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clips", nargs="+", type=Path)
    ap.add_argument("--variants", nargs="+", default=["smoother3_g", "smoother3_bg", "filter3_g", "filter3_bg"])
    ap.add_argument("--out", type=Path, default=None, help="CSV of the rows")
    ap.add_argument("--save", type=Path, default=None, help="folder for each clip's bearings and each variant's path")
    args = ap.parse_args(argv)
    specs = SensorSpecs()
    rows = []
    for clip in args.clips:
        side = json.loads((clip / "clip.json").read_text())
        race = load_race(side["race"])
        tel = load_telemetry(race.telemetry_path, race.track)
        vis = run_vision_stage(clip / "clip.mp4", race.track, tel, float(side["video_offset"]))
        problem = estimate.build_problem(tel, vis.fixes, specs, bearings=vis.bearings)
        truth = truth_from_race(race)
        t0, t1 = float(side["start"]), float(side["end"])
        if args.save:
            args.save.mkdir(parents=True, exist_ok=True)
            vis.bearings.to_csv(args.save / f"{clip.name}_bearings.csv", index=False)
        for key in args.variants:
            c0 = time.perf_counter()
            est = estimate.run_variants(problem, [VARIANT_BY_KEY[key]])[key]
            if args.save:
                pd.DataFrame(np.c_[est.time, est.x[:, :10], est.P_pos.reshape(-1, 9)]).to_csv(
                    args.save / f"{clip.name}_{key}.csv", index=False)
            rej = f"{est.rejected.get('bearing', 0)} / {(est.rejected_backward or {}).get('bearing', 0)}"
            rows.append({"clip": clip.name, "variant": key, "bearings": len(vis.bearings), "rejected": rej,
                         "fixes": len(vis.fixes), **score(est, truth, t0, t1),
                         "run_s": round(time.perf_counter() - c0, 1)})
            print(pd.DataFrame(rows[-1:]).to_string(index=False), flush=True)
    df = pd.DataFrame(rows)
    if args.out:
        df.to_csv(args.out, index=False)
    print(df.to_string(index=False))


if __name__ == "__main__":
    main()
