"""racepath batch: many flights, or a Monte Carlo study, as Dask tasks.

    racepath batch MANIFEST --out DIR [--scheduler ADDRESS] [--workers N]

MANIFEST (YAML or CSV; pipeline.io.manifest) lists flights (what `racepath run` takes) and/or a
Monte Carlo study (seeds x scenarios of simulated races, camera fixes drawn from the truth).
Each flight or race is one task on a LocalCluster of N worker processes, or on the Dask
scheduler at ADDRESS.  A finished task is not run again; a failing one is reported and the
rest go on.  DIR gets one folder per task and the summary (batch_report.md and tables).
"""

from __future__ import annotations

import time

from pipeline.errors import RacepathError
from pipeline.io.atomic import check_output_folder
from pipeline.io.manifest import read_manifest
from pipeline.stages.progress import Progress, stage

HELP = "Run many flights or a Monte Carlo study of simulated races on Dask; summary report."
MAX_WORKERS = 256


def add_arguments(parser):
    parser.add_argument("manifest", help="manifest YAML or CSV (flights and/or monte_carlo)")
    parser.add_argument("--out", required=True, help="output folder (one sub-folder per task + the summary)")
    parser.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: local)")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes (default: 2)")


def _check_study(mc, source) -> None:
    """What every race of a Monte Carlo study shares - track, scenarios, sensor specs (and, with sim_noise
    specs, the simulated sensors made from them), variants - is read before the cluster starts: a mistake in
    it would fail each race the same way, after minutes of work."""
    import numpy as np

    from pipeline.io.sensor_specs import load_specs
    from pipeline.io.track import load_track
    from pipeline.sim.scenario import Scenario, load_scenario
    from pipeline.sim.spec_noise import scenario_from_specs
    from pipeline.stages.flight import select_variants

    try:
        if mc.gates:
            load_track(mc.gates)
        scenarios = [Scenario() if path is None else load_scenario(path) for path in mc.scenarios.values()]
        specs = load_specs(mc.sensors)
        if mc.sim_noise == "specs":  # the simulated sensors from the specs: what the specs must allow for it
            for scenario in scenarios:
                scenario_from_specs(specs, scenario, np.random.default_rng(0))
        select_variants(mc.variants)
    except RacepathError as exc:
        raise RacepathError(f"{source}: monte_carlo: {exc}") from None


def main(args) -> int:
    from pipeline.stages.batch import run_batch, tasks_of
    from pipeline.stages.batch_report import write_batch_report

    if not 1 <= args.workers <= MAX_WORKERS:
        raise RacepathError(f"--workers must be between 1 and {MAX_WORKERS}, got {args.workers}")
    manifest = read_manifest(args.manifest)
    out = check_output_folder(args.out)
    if manifest.monte_carlo is not None:
        _check_study(manifest.monte_carlo, manifest.source)
    n = len(tasks_of(manifest))
    if n == 0:
        raise RacepathError(f"{args.manifest}: no flight and no Monte Carlo race to run")
    where = f"scheduler {args.scheduler}" if args.scheduler else f"a local cluster of {args.workers} workers"
    stage(f"batch: {n} tasks on {where}")
    t = time.perf_counter()
    with Progress("batch", n) as bar:
        results = run_batch(manifest, out, args.scheduler, args.workers,
                            progress=lambda r: bar.update(note=f"{r['name']} {r['status']}"))
    report = write_batch_report(out, results, time.perf_counter() - t, where)
    failed = [r for r in results if r["status"] != "ok"]
    print(f"batch: {len(results) - len(failed)} of {len(results)} tasks ok, {len(failed)} failed -> {report}")
    for r in failed:
        print(f"  {r['name']}: {r['error']}")
    return 3 if failed else 0  # 3: some tasks failed (each reported), the others finished
