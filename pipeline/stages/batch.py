"""Many flights on Dask (``racepath batch``): one task per flight or simulated race, resumable.

What travels: to a worker, a task is a small dict (the flight's input paths and options, or
a race's seed, scenario path and variants); the worker reads its inputs from the shared
file system, writes the run folder ``OUT/<name>/`` and its ``batch.json`` (metrics, a few
kB), and sends only that dict back. So a cluster needs the inputs and OUT on a file system
every worker sees (or a local one with ``--workers``), and the scheduler moves kilobytes.

Resumable: a task whose ``OUT/<name>/batch.json`` says ``ok`` is not run again. A failing
task returns its error (one line) and the others go on.
"""

from __future__ import annotations

import json
import os
import traceback
from pathlib import Path

from pipeline.errors import RacepathError
from pipeline.io.atomic import write_text

RESULT = "batch.json"


def _done(folder: Path) -> dict | None:
    try:
        data = json.loads((folder / RESULT).read_text())
    except (OSError, ValueError):
        return None
    return data if data.get("status") == "ok" else None


def _finish(folder: Path, result: dict) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    write_text(folder / RESULT, json.dumps(result, allow_nan=False, default=float) + "\n")
    return result


def _clean(value):
    """JSON-safe: NaN/inf become None (strict JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, float) and value != value or value in (float("inf"), float("-inf")):
        return None
    return value


def _guarded(kind: str, spec: dict, out: str, work, same=None) -> dict:
    """``work(folder) -> metrics`` unless the task is done with the spec's values of the keys of ``same``
    (key -> the value of a result written before the key existed); errors become the task's one-line result."""
    os.environ.setdefault("RACEPATH_QUIET", "1")  # per worker process, idempotent (threads share it)
    folder = Path(out) / spec["name"]
    done = _done(folder)
    if done is not None and all(done.get(k, old) == spec.get(k) for k, old in (same or {}).items()):
        return {**done, "resumed": True}
    head = {"name": spec["name"], "kind": kind}
    try:
        return _finish(folder, _clean({**head, "status": "ok", **work(folder)}))
    except RacepathError as exc:
        return {**head, "status": "error", "error": str(exc)}
    except Exception as exc:  # noqa: BLE001 - one broken task must not stop the batch
        return {**head, "status": "error", "error": f"internal error: {type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=5)}


def flight_task(spec: dict, out: str) -> dict:
    """Run one flight of a manifest (the job of ``racepath run``)."""

    def work(folder):
        from pipeline.stages.flight import Flight, run_flight

        result = run_flight(Flight(out=folder, jobs=1, **{k: v for k, v in spec.items() if k != "name"}))
        table = result.evaluation.table1
        summary = result.evaluation.truth_summary
        return {"table1_average": table[table["lap"] == "all"].set_index("algorithm")["average"].to_dict(),
                "truth": summary.set_index("variant").to_dict("index") if summary is not None else {},
                "runtime_s": {k: e.runtime_s for k, e in result.estimates.items()}}

    return _guarded("flight", spec, out, work)


def race_task(spec: dict, out: str) -> dict:
    """One simulated race of a Monte Carlo study (pipeline.stages.monte_carlo)."""

    def work(folder):
        from pipeline.io.sensor_specs import load_specs
        from pipeline.io.track import default_track_path, load_track
        from pipeline.sim.scenario import load_scenario
        from pipeline.stages.flight import select_variants
        from pipeline.stages.monte_carlo import run_race

        track = load_track(spec.get("gates") or default_track_path())
        scenario = load_scenario(spec["scenario"]) if spec.get("scenario") else None
        metrics = run_race(folder, track, scenario, spec["seed"], spec.get("laps"),
                           select_variants(spec.get("variants")), load_specs(spec.get("sensors")),
                           spec.get("fixes", "truth") == "truth", sim_noise=spec["sim_noise"])
        return {"seed": spec["seed"], "scenario_name": spec["scenario_name"], "sim_noise": spec["sim_noise"],
                **metrics}

    # a race done with the other noise is run again; before the key, every race had the scenario's
    return _guarded("race", spec, out, work, same={"sim_noise": "scenario"})


def tasks_of(manifest) -> list[tuple]:
    """(function, spec) per flight and per (scenario, seed) of the Monte Carlo study."""
    tasks = [(flight_task, {k: (str(v) if isinstance(v, Path) else v) for k, v in f.items()})
             for f in manifest.flights]
    mc = manifest.monte_carlo
    if mc is not None:
        for scen_name, scen in mc.scenarios.items():
            for seed in mc.seeds:
                tasks.append((race_task, {"name": f"mc-{scen_name}-{seed}", "seed": seed, "scenario_name": scen_name,
                                          "scenario": str(scen) if scen else None,
                                          "gates": str(mc.gates) if mc.gates else None, "laps": mc.laps,
                                          "variants": list(mc.variants) if mc.variants else None,
                                          "fixes": mc.fixes, "sensors": str(mc.sensors) if mc.sensors else None,
                                          "sim_noise": mc.sim_noise}))
    return tasks


def run_batch(manifest, out: Path, scheduler: str | None = None, workers: int = 2, progress=None) -> list[dict]:
    """Every task on a Dask cluster (a LocalCluster of ``workers`` processes, or ``scheduler``)."""
    from dask.distributed import Client, LocalCluster, as_completed

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = tasks_of(manifest)
    if scheduler:
        try:
            client, cluster = Client(scheduler), None
        except (OSError, ValueError, TypeError) as exc:  # no scheduler there, or not an address
            raise RacepathError(f"--scheduler {scheduler}: cannot reach a Dask scheduler: {exc}") from None
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=40)
        client = Client(cluster)
    try:
        futures = [client.submit(fn, spec, str(out), key=f"racepath-{spec['name']}", pure=False)
                   for fn, spec in tasks]
        results = []
        for fut in as_completed(futures):
            results.append(fut.result())
            if progress is not None:
                progress(results[-1])
        order = {spec["name"]: i for i, (_, spec) in enumerate(tasks)}
        return sorted(results, key=lambda r: order[r["name"]])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
