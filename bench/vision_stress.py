"""The held-out STRESS clips of the guided vision stage: rendered with the project's renderer but outside the
variety of the 24 evaluation clips (:mod:`vision_clips`), and TEST-ONLY: no parameter of the detector was chosen
on them, and none may be (they stand for footage nobody here sees).

What each varies beyond the 24 (design x light x lens at 1280x720, 30 fps, 25 m pylons of 5 m base, the two
project paints, the exact camera calibration and video offset):

- another pylon geometry: 20 m pylons with a 6 m base (gates.yaml says the height, as a user's would; it does not
  describe the design);
- other paint hues: a lighter cyan-blue and an orange-red (``PAINT["cyan_blue"]``, ``PAINT["orange_red"]``);
  a mostly white pylon with thin coloured bands;
- 1920x1080 and 960x540; 24 and 60 fps;
- heavy compression (0.5 Mbit/s);
- a camera mount 1.5 deg (pitch) and 1 deg (yaw) off its calibration (the sidecar keeps the nominal camera);
- a video offset one frame off (the sidecar's ``video_offset`` one frame late);
- the sun 3 deg up straight ahead (backlight, glare) and heavy haze (1.2 km visibility).

Each clip is short (2-3 passages) to keep the render bounded.  ``python bench/vision_stress.py --make DIR``
renders the missing ones (one at a time; run it with ``nice``), ``--score DIR`` scores them as
``bench_vision.score_clip`` does (found / true, false, wrong gate, RMS / max ms against the simulator's CG
crossings).  The races are the evaluation set's (``--races``: a ``bench_vision.py --make`` folder).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
# RACEPATH_BENCH_CODE=DIR scores with another checkout's code (e.g. main's worktree), as bench_vision.py does
sys.path.insert(0, str(os.environ.get("RACEPATH_BENCH_CODE", ROOT)))

from vision_clips import camera_of  # noqa: E402

from pipeline.sim.cockpit.scene import LIGHTS, NINTH, OWN, PYLON_DESIGNS, SCENERY, Environment  # noqa: E402
from vision.camera import Camera, mount_rotation  # noqa: E402

# a mostly white pylon: white fabric, the gate colour only on three thin bands (a tenth of a segment's height
# each, the top one a segment) - the colour mask finds short pieces, the walk must bridge long white parts
WHITE_THIN = dataclasses.replace(
    PYLON_DESIGNS["banded"], fabric="white",
    bands=((2 * NINTH, 2 * NINTH + 0.04, OWN), (5 * NINTH, 5 * NINTH + 0.04, OWN), (8 * NINTH, 1.0, OWN)))
# the other hues of the two gate colours
OTHER_HUES = (("blue", "cyan_blue"), ("red", "orange_red"))


@dataclass(frozen=True)
class StressSpec:
    name: str
    seed: int
    window: tuple[float, float]  # telemetry s
    design: str = "solid"  # PYLON_DESIGNS key, or "white_thin"
    hues: tuple = ()
    light: str = "noon"
    lens: str = "fisheye"
    size: tuple[int, int] = (1280, 720)
    fps: float = 30.0
    bitrate: int | None = None
    scenery: str = "open_water"
    env: dict = field(default_factory=dict)  # further Environment overrides
    pylon_height: float | None = None  # gates.yaml's pylon_height of the race copy (None: the race's 25 m)
    base_radius: float | None = None
    mount_error_deg: tuple[float, float] = (0.0, 0.0)  # (pitch, yaw) of the true mount off the calibration
    offset_error_frames: float = 0.0  # the sidecar's video_offset off by this many frames

    def style(self):
        style = WHITE_THIN if self.design == "white_thin" else PYLON_DESIGNS[self.design]
        if self.hues:
            style = dataclasses.replace(style, hues=self.hues)
        if self.base_radius is not None:
            style = dataclasses.replace(style, base_radius=self.base_radius)
        return style


# short windows (the render is the cost: ~0.3-1 s a frame at 1280x720-1920x1080 on a free core), each from
# >= 3 s before its passages: G2 8.2 s, G3 12.1 s, G4 15.5 s of lap 1 (the four races within 40 ms of these)
G2, G3, G4, G2_G3 = (5.2, 8.7), (9.0, 12.5), (12.5, 16.0), (5.5, 13.0)
SPECS = (  # the order they are rendered in
    StressSpec("backlight-hues-banded", seed=3, window=G2, design="banded", hues=OTHER_HUES, lens="pinhole",
               light="low_sun", env=dict(sun_azimuth_deg=0.0, sun_elevation_deg=3.0)),
    StressSpec("hues-solid-1080p", seed=2, window=G3, hues=OTHER_HUES, light="overcast", size=(1920, 1080)),
    StressSpec("white-thin-540p-24fps", seed=3, window=(9.0, 16.0), design="white_thin", size=(960, 540), fps=24.0,
               scenery="river"),
    StressSpec("mount-off-pinhole", seed=1, window=G4, lens="pinhole", mount_error_deg=(1.5, 1.0)),
    StressSpec("h20-base6-banded", seed=1, window=G2_G3, design="banded", lens="pinhole",
               pylon_height=20.0, base_radius=3.0),
    StressSpec("half-mbit-asymmetric", seed=4, window=G3, design="asymmetric", lens="pinhole",
               bitrate=500_000, scenery="corniche"),
    StressSpec("haze-1200m-asymmetric", seed=4, window=G4, design="asymmetric", light="overcast",
               env=dict(visibility_m=1200.0), scenery="river"),
    StressSpec("offset-1frame-60fps-540p", seed=2, window=G3, design="banded", light="low_sun", fps=60.0,
               size=(960, 540), offset_error_frames=1.0, scenery="river"),
)


def race_of(spec: StressSpec, races: Path, out: Path) -> Path:
    """The race folder of a clip: the evaluation race, or a copy with its gates.yaml's pylon height changed."""
    race = Path(races) / f"race_s{spec.seed}"
    if spec.pylon_height is None:
        return race
    copy = Path(out) / f"race_s{spec.seed}_h{spec.pylon_height:g}"
    if not (copy / "truth_highrate.parquet").is_file():
        shutil.copytree(race, copy, dirs_exist_ok=True)
        text = (copy / "gates.yaml").read_text()
        lines = [f"pylon_height: {spec.pylon_height}" if ln.startswith("pylon_height:") else ln
                 for ln in text.splitlines()]
        (copy / "gates.yaml").write_text("\n".join(lines) + "\n")
    return copy


def true_camera(spec: StressSpec) -> tuple[Camera, Camera]:
    """(the camera the clip is rendered with, the calibration its sidecar gives)."""
    nominal = camera_of(spec.lens, 0.0, spec.size)
    if spec.mount_error_deg == (0.0, 0.0):
        return nominal, nominal
    pitch0 = -5.0 if spec.lens == "pinhole" else None
    if pitch0 is None:  # the fisheye's canopy mount: its rotation as given, turned by the error
        raise ValueError("the mount error is rendered on the pinhole only")
    rot = mount_rotation(pitch_deg=pitch0 + spec.mount_error_deg[0], yaw_deg=spec.mount_error_deg[1])
    return dataclasses.replace(nominal, rotation=rot), nominal


def clip_path(folder: Path, spec: StressSpec) -> Path:
    return Path(folder) / "clips" / spec.name / "clip.mp4"


def render(spec: StressSpec, folder: Path, races: Path) -> Path:
    from pipeline.io.sidecar import write_sidecar
    from pipeline.sim.clip import render_clip

    out = clip_path(folder, spec)
    out.parent.mkdir(parents=True, exist_ok=True)
    light = dict(LIGHTS[spec.light])
    light.update(spec.env)
    env = Environment(seed=11 + spec.seed, pylon_style=spec.style(), **SCENERY[spec.scenery], **light)
    truth_cam, calibrated = true_camera(spec)
    res = render_clip(race_of(spec, races, folder), out, size=spec.size, fps=spec.fps, start=spec.window[0],
                      end=spec.window[1], camera=truth_cam, env=env, bitrate=spec.bitrate)
    meta = json.loads(res.sidecar.read_text())
    meta["camera"] = calibrated.to_dict()  # what the user's calibration says
    meta["true_camera"] = truth_cam.to_dict()
    meta["video_offset"] = res.video_offset + spec.offset_error_frames / spec.fps
    meta["true_video_offset"] = res.video_offset
    write_sidecar(out, meta)
    return out


def score(folder: Path, races: Path) -> None:
    from bench_vision import score_clip

    print(f"{'clip':<26} {'found/true':>10} {'false':>5} {'wrong':>5} {'RMS ms':>7} {'max ms':>7}  guided candidates")
    for spec in SPECS:
        video = clip_path(folder, spec)
        if not video.is_file():
            print(f"{spec.name:<26} not rendered")
            continue
        s = score_clip(video, race_of(spec, races, folder), True, True)
        counts = ", ".join(f"{k}: {v}" for k, v in sorted(s["guided"].items()))
        print(f"{spec.name:<26} {s['found']:>4}/{s['true']:<5} {s['false']:>5} {s['wrong']:>5} {s['rms_ms']:7.2f} "
              f"{s['max_ms']:7.2f}  {counts}", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--make", type=Path, help="render the missing stress clips into this folder")
    ap.add_argument("--score", type=Path, help="score the stress clips of this folder")
    ap.add_argument("--races", type=Path, default=Path("/work/vclips"), help="folder of race_s<seed> (vision_clips)")
    ap.add_argument("--only", default="", help="comma-separated clip names")
    a = ap.parse_args()
    only = set(filter(None, a.only.split(",")))
    global SPECS
    if only:
        SPECS = tuple(s for s in SPECS if s.name in only)
    if a.make:
        for spec in SPECS:
            if clip_path(a.make, spec).is_file():
                continue
            t0 = time.time()
            render(spec, a.make, a.races)
            print(f"{time.strftime('%H:%M:%S')} rendered {spec.name} in {time.time() - t0:.0f} s", flush=True)
    if a.score:
        score(a.score, a.races)


if __name__ == "__main__":
    main()
