"""``racepath demo`` as a stage list: simulate -> render -> (exactly what ``run`` runs).

The simulated race goes to ``out/race`` (the race-folder contract), its cockpit
video to ``out/clip.mp4`` (+ ``clip.json`` sidecar, ``clip_truth.csv``), then the
telemetry is loaded back from the race folder as a user's log would be, and
:func:`pipeline.job.run_job` estimates, evaluates, records and reports,
scored against the simulated truth.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from pipeline.stages import job
from pipeline.stages.progress import Progress, stage
from pipeline.stages.vision import run_vision_stage

DEMO_VIDEO_OFFSET = 0.37  # s: the camera clock runs 0.37 s ahead of the logger (a camera clock set by hand)


def simulate(out: Path, track, laps, seed):
    from pipeline.io.race_folder import write_race
    from pipeline.sim.race import simulate_race
    from pipeline.sim.scenario import Scenario

    race = simulate_race(track, Scenario(), seed=seed, laps=laps)
    write_race(race, out / "race")
    return race


def render(out: Path, race_dir: Path, size, fps) -> Path:
    from pipeline.sim.clip import render_race_clip

    bar = None

    def progress(done, total, seconds):
        nonlocal bar
        if bar is None:
            bar = Progress("render", total)
        bar.update(done - bar.done)

    try:
        return render_race_clip(race_dir, out / "clip.mp4", size=size, fps=fps, video_offset=DEMO_VIDEO_OFFSET,
                                progress=progress)
    finally:
        if bar is not None:
            bar.close()


def run_demo(out: Path, track, *, laps=None, size=(640, 360), fps=30.0, seed=1, variants=None, specs=None, jobs=1,
             profile="robust"):
    from pipeline.io.race_folder import load_race
    from pipeline.io.telemetry import load_telemetry
    from pipeline.stages.results import VARIANTS

    out = Path(out)
    timings = {}
    t = time.perf_counter()
    stage("simulating the race")
    simulate(out, track, laps, seed)
    race = load_race(out / "race")
    # the race folder's gates.yaml is the track as published (its lap count); vision associates passages
    # with the laps actually flown
    flown = dataclasses.replace(race.track, laps=int(race.meta["laps"]))
    timings["simulate"] = time.perf_counter() - t

    t = time.perf_counter()
    stage(f"rendering the cockpit video {size[0]}x{size[1]} at {fps:g} fps")
    clip = render(out, out / "race", size, fps)
    timings["render"] = time.perf_counter() - t

    t = time.perf_counter()
    tel = load_telemetry(race.telemetry_path, race.track)
    truth = job.truth_from_race(race)
    timings["load"] = time.perf_counter() - t

    t = time.perf_counter()
    stage(f"vision on {clip.name}")
    vision = run_vision_stage(clip, flown, tel, DEMO_VIDEO_OFFSET, announce=stage)
    timings["vision"] = time.perf_counter() - t

    notes = [f"simulated race: seed {seed}, {race.meta['laps']} laps, {race.meta['duration']:.1f} s, "
             f"unreliable GPS windows {', '.join(f'{a:.1f}-{b:.1f} s' for a, b in truth.windows)}",
             f"video: {clip.name} {size[0]}x{size[1]} at {fps:g} fps, offset {DEMO_VIDEO_OFFSET:+.2f} s",
             f"vision: {vision.stats.get('fixes', 0)} camera fixes of {len(truth.passages)} passages"]
    return job.run_job(out, flown, tel, vision, truth=truth, variants=variants or VARIANTS, specs=specs,
                          jobs=jobs, timings=timings, notes=notes, profile=profile)
