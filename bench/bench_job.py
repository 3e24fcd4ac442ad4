"""Wall time of the estimation job: the paper's 12 variants (Filter / Smoother 1-3, with and without the camera
fixes) on a simulated race, per variant, and against the flight's length.

    nice -n 10 python bench/bench_job.py [--seconds 120] [--lengths 30 120 600] [--jobs 2] [--profile]
    nice -n 10 python bench/bench_job.py --repo /work/main ...     # the same bench on another checkout
    nice -n 10 python bench/bench_job.py --bearings                # + Filter / Smoother 3 + B, + B + G (issue 18)

The race: the default track, seed 1, robust profile (18 states, gate, GPS offset IMM), IMU 50 Hz, GPS 5 Hz,
camera fixes drawn at the true passages with the vision's error model (pipeline.stages.monte_carlo), cut to
``--seconds`` of flight.  ``--jobs``: worker processes (the job's default on this machine: 2).  CPU =
user + system time of this process and the pool's workers (less sensitive to other processes' load).  The
per-variant times are each task's own wall time (a smoother includes its forward filter; the two run in one task).
``--bearings``: the 12 variants and the four bearing variants (Filter 3 + B, Smoother 3 + B, Filter 3 + B + G,
Smoother 3 + B + G), the per-frame pylon bearings drawn from the truth as the Monte Carlo does
(pipeline.sim.bearings.bearings_from_truth, 30 fps, drawn white: ``bearings_white=False``); issue 18's cost bar
is this job on a 2-min race <= 8 s on 2 cores.  ``--profile``: the variants in this process under cProfile, the
25 functions of most own time.
Figures depend on the machine's load: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time


def _problem(seconds: float, seed: int = 1, bearings: bool = False):
    import dataclasses

    import numpy as np

    from pipeline.io.sensor_specs import load_specs
    from pipeline.io.telemetry import telemetry_from_frame
    from pipeline.io.track import default_track_path, load_track
    from pipeline.sim.race import simulate_race
    from pipeline.stages import estimate
    from pipeline.stages.monte_carlo import fixes_from_truth

    track = load_track(default_track_path())
    lap = 41.0  # s, one lap of the default track at race speed (simulated: 82 s for 2 laps)
    race = simulate_race(track, seed=seed, laps=int(np.ceil(seconds / lap)) + 1)
    tel = telemetry_from_frame(race.telemetry, race.track, source=f"bench race seed {seed}")
    fixes = fixes_from_truth(race, np.random.default_rng([seed, 7]))
    table = None
    if bearings:  # as pipeline.stages.monte_carlo.run_race draws them
        from pipeline.sim.bearings import bearings_from_truth

        table = bearings_from_truth(race, np.random.default_rng([seed, 11]))
    prob = estimate.build_problem(tel, fixes, load_specs(None), profile="robust", bearings=table,
                                  bearings_white=False)
    keep = prob.t_u <= prob.t_u[0] + seconds
    if prob.t_u[-1] - prob.t_u[0] < seconds - 1.0:
        raise SystemExit(f"the simulated race is {prob.t_u[-1] - prob.t_u[0]:.0f} s, shorter than {seconds:g} s")
    return dataclasses.replace(prob, t_u=prob.t_u[keep], u=prob.u[keep])


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the pool's workers)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _variants(bearings: bool):
    """The paper's 12 variants, and with ``bearings`` the four "+ B" ones."""
    from pipeline.stages.results import VARIANTS

    return list(VARIANTS[:12]) + ([v for v in VARIANTS if v.bearings] if bearings else [])


def _run(problem, jobs: int, bearings: bool = False):
    """(wall s, CPU s, estimates) of the 12 variants (and the bearing variants)."""
    from pipeline.stages import estimate

    t0, c0 = time.perf_counter(), _cpu()
    est = estimate.run_variants(problem, _variants(bearings), jobs=jobs)
    return time.perf_counter() - t0, _cpu() - c0, est


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", default=os.path.join(os.path.dirname(__file__), ".."))
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--lengths", type=float, nargs="*", default=[])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--bearings", action="store_true", help="add the four bearing variants (issue 18's bar)")
    args = ap.parse_args(argv)
    sys.path.insert(0, os.path.abspath(args.repo))
    import estimation

    print(f"estimation from {os.path.dirname(estimation.__file__)}")
    B = args.bearings
    _run(_problem(5.0, bearings=B), 1, B)  # warm-up: numba kernels loaded (or compiled) from the cache
    prob = _problem(args.seconds, bearings=B)
    K = len(prob.t_u)
    if args.profile:
        import cProfile
        import pstats

        pr = cProfile.Profile()
        pr.enable()
        wall, _, _ = _run(prob, 1, B)
        pr.disable()
        print(f"\n{len(_variants(B))} variants, {args.seconds:g} s, in-process under cProfile: {wall:.2f} s")
        pstats.Stats(pr).sort_stats("tottime").print_stats(25)
        return 0
    wall, cpu, est = _run(prob, args.jobs, B)
    nb = 0 if prob.bearings is None else int((prob.bearings.times <= prob.t_u[-1]).sum())
    print(f"\n{len(est)}-variant job, {args.seconds:g} s race ({K} IMU samples"
          f"{f', {nb} pylon bearings' if B else ''}), jobs {args.jobs}: {wall:.2f} s wall, "
          f"{cpu:.2f} s CPU (all processes)")
    print(f"{'variant':<16} {'task time [s]':>13}")
    for e in est.values():
        print(f"{e.variant.label:<16} {e.runtime_s:13.2f}")
    if args.lengths:
        print(f"\n{'flight [s]':>10} {'job wall [s]':>12} {'job CPU [s]':>12} {'CPU per flight s [ms]':>22}")
        for sec in args.lengths:
            w, c, _ = _run(_problem(sec, bearings=B), args.jobs, B)
            print(f"{sec:10g} {w:12.2f} {c:12.2f} {1e3 * c / sec:22.1f}")
    load = os.getloadavg()
    print(f"\nload average: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
