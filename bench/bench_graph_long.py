"""Run time and memory of Smoother 4 on a long flight (docs/graph.md, "Long flights").

Two steps in separate processes, so the memory figure is the smoother's, not the simulator's:
``--make DIR`` simulates ``--laps`` laps of the default track with IMU, AHRS, baro and TAS at
``--rate`` Hz and clean GPS at 5 Hz and writes the race folder; ``--run DIR`` loads its telemetry,
builds the problem (default sensor specs, no camera fixes), runs Smoother 4 and prints the run
time, the peak resident memory of the process (ru_maxrss) and the horizontal RMSE against truth.

    python bench/bench_graph_long.py --make /tmp/long --laps 88 --rate 100   # ~1 h of flight
    python bench/bench_graph_long.py --run /tmp/long
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one

from pipeline.io.race_folder import load_race, write_race  # noqa: E402
from pipeline.io.sensor_specs import SensorSpecs  # noqa: E402
from pipeline.io.telemetry import load_telemetry  # noqa: E402
from pipeline.io.track import default_track_path, load_track  # noqa: E402
from pipeline.sim.race import simulate_race  # noqa: E402
from pipeline.sim.scenario import parse_scenario  # noqa: E402
from pipeline.stages import estimate, graph_variant  # noqa: E402


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make(out: Path, laps: int, rate: float) -> None:
    track = load_track(default_track_path())
    sc = parse_scenario({"gps": {"windows": []}, "imu": {"rate": rate}, "ahrs": {"rate": rate},
                         "baro": {"rate": rate}, "tas": {"rate": rate}})
    t0 = time.perf_counter()
    write_race(simulate_race(track, sc, seed=1, laps=laps), out)
    print(f"simulated {laps} laps at {rate:g} Hz in {time.perf_counter() - t0:.0f} s -> {out}")


def run(folder: Path) -> None:
    race = load_race(folder)
    tel = load_telemetry(race.telemetry_path, race.track)
    problem = estimate.build_problem(tel, None, SensorSpecs())
    before = _rss_mb()
    t0, c0 = time.perf_counter(), time.process_time()
    res = graph_variant.run_graph(problem, camera=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    truth = race.truth
    tt = truth["time"].to_numpy(float)
    sel = (tt >= res.time[0]) & (tt <= res.time[-1])
    est = np.stack([np.interp(tt[sel], res.time, res.x[:, 7 + i]) for i in range(2)], axis=1)
    err = np.linalg.norm(est - truth[["x_E", "y_E"]].to_numpy(float)[sel], axis=1)
    print(f"flight {tel.imu.time[-1] - tel.imu.time[0]:.0f} s, IMU {len(problem.t_u)} samples at "
          f"{1 / np.median(np.diff(problem.t_u)):.0f} Hz, {len(res.keyframes)} keyframes, {res.windows} windows")
    print(f"Smoother 4: {wall:.1f} s wall ({cpu:.1f} s CPU), peak RSS {_rss_mb():.0f} MB "
          f"(before the smoother {before:.0f} MB), "
          f"horizontal RMSE {np.sqrt(np.mean(err**2)):.2f} m, max {err.max():.2f} m")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--make", type=Path)
    ap.add_argument("--run", type=Path)
    ap.add_argument("--laps", type=int, default=88)
    ap.add_argument("--rate", type=float, default=100.0)
    args = ap.parse_args(argv)
    if args.make:
        make(args.make, args.laps, args.rate)
    if args.run:
        run(args.run)


if __name__ == "__main__":
    main()
