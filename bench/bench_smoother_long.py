"""Peak memory and time of the two-filter smoother on a flight of 1 h at 100 Hz (360 000 grid points).

    nice -n 10 python bench/bench_smoother_long.py [--points 360000] [--variant ukf]
    nice -n 10 python bench/bench_smoother_long.py --make DIR [--laps 88] [--rate 100]   # a simulated 1 h race
    nice -n 10 python bench/bench_smoother_long.py --race DIR [--key smoother3]          # a variant on it
    nice -n 10 python bench/bench_smoother_long.py --race DIR --repo /work/main          # another checkout's code

``--make`` / ``--race`` (two processes, so the peak is the estimation's, not the simulator's): the race
simulator (pipeline.sim.race, default track, clean GPS 5 Hz, IMU, AHRS, baro and TAS all at ``--rate``) flies
``--laps`` laps (88 laps of the default track = 3968 s; the track's 50-lap limit, a guard on user input, is
lifted for this bench only) in ~1-2 min, where the synthetic flight below takes ~50 min for as many points;
``--race`` loads its telemetry only (no truth), builds the robust-profile problem (no camera fixes) and runs
one variant through pipeline.stages.estimate.run_variants (a smoother runs its forward pass inside), printing
ru_maxrss before and after and the CPU time.

The flight is the model-consistent synthetic flight of the tests (tests/support/smoother_flight.py), IMU
50 Hz with AHRS, TAS and baro at every IMU sample and GPS at 5 Hz (the worst case for the stored
innovations), ``points`` IMU samples long: the smoother's memory is per grid point, so 360 000 points at
50 Hz (2 h) hold what 1 h at 100 Hz holds.  Prints the peak resident memory of the process (ru_maxrss,
including the simulated flight and the loaded libraries), before and after the smoother, its CPU and wall
time.  tests/estimation/test_smoother_memory.py measures the per-point slope on short flights.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if "--repo" in sys.argv:  # the same bench on another checkout (before / after)
    ROOT = Path(sys.argv[sys.argv.index("--repo") + 1]).resolve()
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from estimation import smoother  # noqa: E402
from tests.support.smoother_flight import DT, make_flights  # noqa: E402


def _rss_gb() -> float:
    """Peak resident memory of the process so far [GB] (ru_maxrss: kB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def _rss_now_gb() -> float:
    """Current resident memory [GB] (Linux /proc; the peak so far where it is missing)."""
    try:
        with open("/proc/self/status") as fh:
            return next(int(ln.split()[1]) for ln in fh if ln.startswith("VmRSS:")) / 1e6
    except (OSError, StopIteration):
        return _rss_gb()


def make_race(out: Path, laps: int, rate: float) -> None:
    import pipeline.sim.race as race_sim
    from pipeline.io.race_folder import write_race
    from pipeline.io.track import default_track_path, load_track
    from pipeline.sim.scenario import parse_scenario

    race_sim.MAX_LAPS = max(race_sim.MAX_LAPS, laps)  # this bench only (module docstring)
    sc = parse_scenario({"gps": {"windows": []}, "imu": {"rate": rate}, "ahrs": {"rate": rate},
                         "baro": {"rate": rate}, "tas": {"rate": rate}})
    t0 = time.perf_counter()
    write_race(race_sim.simulate_race(load_track(default_track_path()), sc, seed=1, laps=laps), out)
    print(f"simulated {laps} laps at {rate:g} Hz in {time.perf_counter() - t0:.0f} s -> {out}")


def run_race(folder: Path, key: str) -> None:
    from pipeline.io.sensor_specs import SensorSpecs
    from pipeline.io.telemetry import load_telemetry
    from pipeline.io.track import load_track
    from pipeline.stages import estimate
    from pipeline.stages.results import VARIANT_BY_KEY

    # the telemetry only: the race folder's truth tables (2 GB in memory for 1 h) are not the estimation's
    tel = load_telemetry(folder / "telemetry.parquet", load_track(folder / "gates.yaml"))
    problem = estimate.build_problem(tel, None, SensorSpecs())
    del tel
    before, held = _rss_gb(), _rss_now_gb()
    c0, t0 = time.process_time(), time.time()
    est = estimate.run_variants(problem, [VARIANT_BY_KEY[key]], jobs=1)[key]
    K = est.time.shape[0]
    print(f"{key}: flight {problem.t_u[-1] - problem.t_u[0]:.0f} s, {len(problem.t_u)} IMU samples, {K} estimate "
          f"rows; {time.process_time() - c0:.1f} s CPU, {time.time() - t0:.1f} s wall; peak RSS {_rss_gb():.2f} GB "
          f"(before the variant: peak {before:.2f} GB while loading, {held:.2f} GB held)", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=360_000)
    ap.add_argument("--variant", default="ukf", choices=["ukf", "aukf", "imm"])
    ap.add_argument("--make", type=Path)
    ap.add_argument("--laps", type=int, default=88)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--race", type=Path)
    ap.add_argument("--key", default="smoother3", help="variant key (pipeline.stages.results.VARIANTS)")
    ap.add_argument("--repo", help="run another checkout's code (read before the imports)")
    args = ap.parse_args(argv)
    if args.make or args.race:
        if args.make:
            make_race(args.make, args.laps, args.rate)
        if args.race:
            run_race(args.race, args.key)
        return 0
    t0 = time.time()
    f = make_flights([1], args.points * DT, slow_rate=1.0 / DT)[0]
    streams = f.streams()
    print(f"flight: {f.t.size} IMU samples simulated in {time.time() - t0:.0f} s; peak RSS so far {_rss_gb():.2f} GB",
          flush=True)
    c0, t1 = time.process_time(), time.time()
    res = smoother.smooth(args.variant, f.t, f.u, streams, f.x0, f.P0, f.Q1, f.Q2)
    print(f"smoother ({args.variant}, two-filter): {res.time.size} grid points, {time.process_time() - c0:.1f} s CPU, "
          f"{time.time() - t1:.1f} s wall, peak RSS {_rss_gb():.2f} GB, result arrays {res.nbytes() / 1e9:.2f} GB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
