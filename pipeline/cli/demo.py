"""racepath demo: simulate a paper-like race on the embedded track, render its cockpit video, run it.

    racepath demo [--out DIR] [--laps N] [--size WxH] [--fps N] [--seed N] [--variants ...] [--spawn]

1. simulate: the ``paper-like`` scenario on gates.yaml (GPS jammed between gates
   5 and 8 in lap 1 and between gates 5 and 1 in lap 2), with truth;
2. render: the cockpit video of that race (non-zero video offset, as a real camera);
3. run: exactly what ``racepath run`` runs, scored against the simulated truth.

The race and the clip are kept in ``DIR/race`` and ``DIR/clip.mp4``.
"""

from __future__ import annotations

import time
from pathlib import Path

from pipeline.cli.args import finite_float, parse_size
from pipeline.cli.run import add_common, check_jobs, parse_variants
from pipeline.errors import RacepathError
from pipeline.io.atomic import check_output_folder
from pipeline.io.sensor_specs import load_specs
from pipeline.io.track import default_track_path, load_track
from pipeline.stages.progress import stage

HELP = ("Simulate a paper-like race on the default track, render its video, and run the 12 variants and Smoother 4 "
        "on it.")
DEFAULT_SIZE = "640x360"


def add_arguments(parser):
    parser.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    parser.add_argument("--gates", default=str(default_track_path()), help="track (default: the embedded one)")
    parser.add_argument("--laps", type=int, default=None, help="laps to fly (default: the track's, 2)")
    parser.add_argument("--size", default=DEFAULT_SIZE, help=f"video size WxH (default: {DEFAULT_SIZE})")
    parser.add_argument("--fps", type=finite_float, default=30.0, help="video frame rate (default: 30)")
    parser.add_argument("--seed", type=int, default=1, help="simulation seed (default: 1)")
    add_common(parser)




def main(args) -> int:
    size = parse_size(args.size)
    if args.laps is not None and not 1 <= args.laps <= 10:
        raise RacepathError(f"--laps must be between 1 and 10, got {args.laps}")
    if not 1.0 <= args.fps <= 240.0:
        raise RacepathError(f"--fps must be between 1 and 240, got {args.fps}")
    variants = parse_variants(args.variants)
    jobs = check_jobs(args.jobs)
    specs = load_specs(args.sensors)
    track = load_track(args.gates)
    check_output_folder(args.out)
    from pipeline.stages import demo as demo_job

    t = time.perf_counter()
    stage(f"demo on {track.name}: {args.laps or track.laps} laps, video {size[0]}x{size[1]} at {args.fps:g} fps")
    result = demo_job.run_demo(Path(args.out), track, laps=args.laps, size=size, fps=args.fps, seed=args.seed,
                               variants=variants, specs=specs, jobs=jobs, profile=args.profile)
    from pipeline.cli.run import print_summary

    print_summary(result)
    print(f"demo finished in {time.perf_counter() - t:.1f} s; open {Path(args.out) / 'racepath.rrd'} with rerun")
    if args.spawn:
        from pipeline.stages.record import spawn_viewer

        spawn_viewer(Path(args.out) / "racepath.rrd")
    return 0
