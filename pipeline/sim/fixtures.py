"""Regenerate the video test fixtures under tests/fixtures/ (docs: tests/fixtures/README.md).

    python -m pipeline.sim.fixtures [--race DIR] [--out tests/fixtures]

Without ``--race`` it simulates the embedded track with seed 1 (``racepath simulate``)
into a temporary folder.  Each clip is 640x360 at 30 fps, a few seconds of that race.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from pipeline.errors import RacepathError
from pipeline.io.race_folder import write_race
from pipeline.io.sidecar import read_sidecar, write_sidecar
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.clip import render_clip
from pipeline.sim.race import simulate_race

SEED = 1
SIZE = (640, 360)
FPS = 30.0
# name: (start, end) telemetry seconds of the seed-1 race, and what the clip shows
CLIPS = {
    "g1_g2": (3.0, 9.0, "level approach to the start gate G1, through it and through G2 (pylons leave on both sides)"),
    "knife_edge_g3": (10.5, 13.5, "rolling +-70 deg into the knife-edge gate G3 and through it"),
    "high_g_turn": (15.0, 19.0, "through G4, then the 9 g right turn banked 70-85 deg"),
    "no_gate": (38.0, 42.0, "the vertical turn after G9: climbing, rolled past 90 deg, no gate passage"),
}
RACE_FILES = ("gates.yaml", "passages.csv", "meta.yaml")


def simulate(folder: Path) -> Path:
    track = load_track(default_track_path())
    return write_race(simulate_race(track, seed=SEED), folder)


def make(race: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "race").mkdir(exist_ok=True)
    for name in RACE_FILES:
        shutil.copyfile(race / name, out / "race" / name)
    for name, (start, end, what) in CLIPS.items():
        result = render_clip(race, out / f"{name}.mp4", size=SIZE, fps=FPS, start=start, end=end)
        meta = dict(read_sidecar(result.video).data)
        meta["race"] = "race"  # the copy beside the clips (gates.yaml, passages.csv, meta.yaml)
        meta["shows"] = what
        write_sidecar(result.video, meta)
        size = result.video.stat().st_size / 1e6
        print(f"{name:15s} {result.frames:4d} frames  {size:5.2f} MB  {result.fps_rendered:5.1f} frames/s  {what}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.sim.fixtures", description=__doc__.splitlines()[0])
    parser.add_argument("--race", default=None, help="race folder (default: simulate seed 1 into a temp folder)")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[2] / "tests" / "fixtures"))
    args = parser.parse_args(argv)
    try:
        if args.race:
            make(Path(args.race), Path(args.out))
        else:
            with tempfile.TemporaryDirectory() as tmp:
                make(simulate(Path(tmp) / "race"), Path(args.out))
    except RacepathError as exc:
        print(f"make_fixtures: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
