"""Wall time of each stage of ``racepath demo`` and of the whole run, printed as a table.

    python bench/bench_demo.py [--laps N] [--size WxH] [--fps N] [--jobs N] [--out DIR]

Runs the demo exactly as the CLI does (simulate, render, vision, the 12 variants,
evaluate, record, report) and prints the stage timings and each variant's own
filter/smoother run time.  On a shared machine the figures include the load of
other processes: quote them with the load average printed at the end.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pipeline.cli.args import parse_size  # noqa: E402
from pipeline.io.track import default_track_path, load_track  # noqa: E402
from pipeline.stages.demo import run_demo  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laps", type=int, default=None)
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    args = ap.parse_args()
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="racepath-bench-"))
    track = load_track(default_track_path())
    t0 = time.perf_counter()
    res = run_demo(out, track, laps=args.laps, size=parse_size(args.size), fps=args.fps, jobs=args.jobs)
    total = time.perf_counter() - t0
    print(f"\nracepath demo: {args.laps or track.laps} laps, video {args.size} at {args.fps:g} fps, jobs {args.jobs}")
    print(f"{'stage':<12} {'wall [s]':>9} {'share':>7}")
    for name, sec in res.timings.items():
        print(f"{name:<12} {sec:9.2f} {100 * sec / total:6.1f}%")
    print(f"{'whole demo':<12} {total:9.2f} {100.0:6.1f}%")
    print(f"\n{'variant':<16} {'run time [s]':>12}  (forward filter; smoothers include their forward run)")
    for est in res.estimates.values():
        print(f"{est.variant.label:<16} {est.runtime_s:12.2f}")
    load = os.getloadavg()
    print(f"\nload average during the run: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores")
    print(f"outputs in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
