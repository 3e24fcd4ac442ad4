"""Automatic video sync accuracy: clips of a simulated race, the telemetry clock shifted.

    python bench/bench_sync.py [--seed 3] [--clips 10] [--length 20] [--size 320x180] [--work DIR]

Renders ``--clips`` clips of ``--length`` s at random start times of one simulated 2-lap race
(320x180 is enough: the alignment runs at 160 px width), shifts the log's clock by offsets
from -600 s to +600 s, and prints per clip the offset error, the stated sigma, the correlation,
and whether the clip holds a gate passage.  A clip whose manoeuvres repeat a lap later fits
two offsets; the sync then refuses (printed as "refused"), which is the right answer.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.cli.args import parse_size  # noqa: E402
from pipeline.io.race_folder import load_race, write_race  # noqa: E402
from pipeline.io.sidecar import read_sidecar  # noqa: E402
from pipeline.io.telemetry import load_telemetry  # noqa: E402
from pipeline.io.track import default_track_path, load_track  # noqa: E402
from pipeline.sim.clip import render_clip  # noqa: E402
from pipeline.sim.race import simulate_race  # noqa: E402
from vision.camera import Camera  # noqa: E402
from vision.clock_sync import SyncError, synchronise  # noqa: E402
from vision.decode import iter_frames, prefetch  # noqa: E402
from vision.ego_rotation import roll_increments  # noqa: E402

SHIFTS = (-600.0, -137.25, 0.0, 251.3, 600.0)
LAP = 41.7  # s: one lap of the default track


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--clips", type=int, default=10)
    ap.add_argument("--length", type=float, default=20.0)
    ap.add_argument("--size", default="320x180")
    ap.add_argument("--work", default=None)
    args = ap.parse_args(argv)
    work = Path(args.work or tempfile.mkdtemp(prefix="bench_sync_"))
    race_dir = work / "race"
    if not (race_dir / "meta.yaml").exists():
        write_race(simulate_race(load_track(default_track_path()), seed=args.seed), race_dir)
    race = load_race(race_dir)
    tel = load_telemetry(race.telemetry_path, race.track)
    duration = float(race.meta["duration"])
    rng = np.random.default_rng(args.seed)
    starts = np.sort(rng.uniform(1.0, duration - args.length - 1.0, args.clips))
    rows = []
    for i, start in enumerate(starts):
        clip = work / f"clip{i}.mp4"
        if not clip.exists():
            render_clip(race_dir, clip, size=parse_size(args.size), fps=30.0, start=float(start),
                        end=float(start + args.length))
        side = read_sidecar(clip)
        cam = Camera.from_dict(side.camera)
        t = time.perf_counter()
        inc = roll_increments(prefetch(iter_frames(clip)), (cam.K[0, 2], cam.K[1, 2]))
        t_inc = time.perf_counter() - t
        passage = bool(((race.passages["time"] > start) & (race.passages["time"] < start + args.length)).any())
        # "race": the whole 2-lap log; "lap": the log cut to the clip +- one third of a lap (the lap known)
        window = (tel.imu.time > start - LAP / 3) & (tel.imu.time < start + args.length + LAP / 3)
        for (log, sel), shift in itertools.product((("race", slice(None)), ("lap", window)), SHIFTS):
            tt = tel.imu.time[sel] + shift
            true = side.video_offset - shift
            t = time.perf_counter()
            try:
                r = synchronise(inc.t0, inc.t1, inc.dtheta, inc.ok, tt, tel.imu.values[sel, 3:6], cam.rotation[:, 2])
                row = dict(error_ms=1e3 * (r.offset - true), sigma_ms=1e3 * r.sigma, rho=r.correlation,
                           runner_up=r.runner_up, status="ok")
            except SyncError as exc:
                row = dict(error_ms=np.nan, sigma_ms=np.nan, rho=np.nan, runner_up=np.nan,
                           status="refused: " + str(exc).split("(")[0].strip())
            rows.append(dict(clip=i, log=log, start=round(float(start), 2), passage=passage, shift=shift,
                             true_offset=true,
                             **row, increments_s=t_inc, sync_s=time.perf_counter() - t))
        print(pd.DataFrame(rows[-2 * len(SHIFTS):]).to_string(index=False), flush=True)
    table = pd.DataFrame(rows)
    table.to_csv(work / "bench_sync.csv", index=False)
    for log, sub in table.groupby("log"):
        ok = sub[sub["status"] == "ok"]
        wrong = int((np.abs(ok["error_ms"]) > 100).sum())
        print(f"\nlog '{log}': {len(ok)} of {len(sub)} (clip, shift) cases synchronised, {wrong} wrong (> 100 ms), "
              f"{len(sub) - len(ok)} refused; |error| max {np.abs(ok['error_ms']).max():.2f} ms, "
              f"RMS {np.sqrt(np.mean(ok['error_ms'] ** 2)):.2f} ms; "
              f"|error| <= 3 sigma in {np.mean(np.abs(ok['error_ms']) <= 3 * ok['sigma_ms']):.0%}")
        print(sub.groupby("clip").agg(start=("start", "first"), passage=("passage", "first"),
                                      status=("status", "first"), err_max=("error_ms", lambda e: np.abs(e).max()),
                                      sigma=("sigma_ms", "mean"), rho=("rho", "mean")).to_string())
    print(f"files in {work}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
