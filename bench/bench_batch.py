"""Wall time of one small Monte Carlo batch on 1 and on 2 Dask workers, side by side, and what a task moves.

    nice -n 10 python bench/bench_batch.py [--races 8] [--first-seed 101] [--sim-noise specs]
        [--variants ...] [--out DIR]

The same batch (``--races`` seeds of the default track, 1 lap, fixes from the truth, every variant) runs
twice into fresh folders, first on a LocalCluster of 1 worker, then of 2 (``pipeline.stages.batch.run_batch``),
after a warm-up race that is not counted (the first run in a fresh environment compiles numba's kernels
into its cache: measured 159 s against 43 s wall for one race without it).
Printed per run: wall time, CPU time of the workers (user + system of the finished child processes,
from getrusage: less sensitive to other processes' load than the wall time), the load average before and
after; then the ratio 1 worker / 2 workers of wall and CPU; and the bytes a task moves through the
scheduler (its pickled spec in, its pickled result back) against the bytes it writes to the shared file
system (its run folder).  With other processes on the machine the wall ratio is a lower bound of what
2 idle cores give.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pickle
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(manifest, out: Path, workers: int):
    from pipeline.stages.batch import run_batch

    load0, cpu0, t0 = os.getloadavg()[0], _children_cpu(), time.perf_counter()
    results = run_batch(manifest, out, workers=workers)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    failed = [r["name"] for r in results if r.get("status") != "ok"]
    if failed:
        raise SystemExit(f"bench_batch: tasks failed: {failed}")
    return {"workers": workers, "wall_s": wall, "cpu_s": cpu, "load_before": load0, "load_after": os.getloadavg()[0],
            "results": results}


def _bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def main(argv=None) -> None:
    from pipeline.io.manifest import Manifest, MonteCarlo
    from pipeline.stages.batch import tasks_of

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--races", type=int, default=8)
    ap.add_argument("--first-seed", type=int, default=101)
    ap.add_argument("--sim-noise", default="specs", choices=("specs", "scenario"))
    ap.add_argument("--variants", nargs="*", default=None, help="default: every variant")
    ap.add_argument("--out", type=Path, default=None, help="scratch folder (default: a temporary one, removed)")
    args = ap.parse_args(argv)
    os.environ["RACEPATH_QUIET"] = "1"
    seeds = tuple(range(args.first_seed, args.first_seed + args.races))
    manifest = Manifest(Path("bench_batch.yaml"), [], MonteCarlo(seeds, {"default": None}, laps=1, fixes="truth",
                                                                  variants=args.variants, sim_noise=args.sim_noise))
    scratch = Path(tempfile.mkdtemp(prefix="bench_batch_", dir=args.out))
    try:
        # warm-up, not counted: numba's kernel cache and the imports' byte code, which the first run alone pays
        _run(dataclasses.replace(manifest, monte_carlo=dataclasses.replace(manifest.monte_carlo, seeds=seeds[:1])),
             scratch / "warm-up", 1)
        runs = [_run(manifest, scratch / f"w{n}", n) for n in (1, 2)]
        variants = " ".join(args.variants or ["all"])
        print(f"{args.races} races (seeds {seeds[0]}-{seeds[-1]}, 1 lap, variants {variants}, "
              f"sim_noise {args.sim_noise}), "
              f"{os.cpu_count()} cores")
        print("| workers | wall [s] | workers' CPU [s] | load before | load after |")
        print("|---:|---:|---:|---:|---:|")
        for r in runs:
            print(f"| {r['workers']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['load_before']:.1f} | "
                  f"{r['load_after']:.1f} |")
        one, two = runs
        print(f"ratio 1 / 2 workers: wall {one['wall_s'] / two['wall_s']:.2f}, CPU {one['cpu_s'] / two['cpu_s']:.2f}")
        (_, spec), result = tasks_of(manifest)[0], two["results"][0]
        folder = scratch / "w2" / spec["name"]
        print(f"one task: spec sent {len(pickle.dumps(spec))} B, result back {len(pickle.dumps(result))} B "
              f"(pickled), run folder written {_bytes(folder) / 1e6:.2f} MB "
              f"({sum(1 for p in folder.rglob('*') if p.is_file())} files)")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
