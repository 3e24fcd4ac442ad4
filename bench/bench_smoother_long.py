"""Peak memory and time of the two-filter smoother on a flight of 1 h at 100 Hz (360 000 grid points).

    nice -n 10 python bench/bench_smoother_long.py [--points 360000] [--variant ukf]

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
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from estimation import smoother  # noqa: E402
from tests.support.smoother_flight import DT, make_flights  # noqa: E402


def _rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB on Linux


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=360_000)
    ap.add_argument("--variant", default="ukf", choices=["ukf", "aukf", "imm"])
    args = ap.parse_args(argv)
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
