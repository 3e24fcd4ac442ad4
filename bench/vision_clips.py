"""The evaluation clips of the vision stage: pylon design x light x lens, 1280x720, each flying
G2-G7 of one lap (6 passages, the high-g turn after G4 among them) of a simulated race.

Every clip also varies what the detector must survive without being told: the venue (open
water, a river between built-up banks with red roofs, the corniche; boats of both pylon
colours everywhere), haze, engine vibration, a rolling shutter and the bit rate (down to
1 Mbit/s).  Which clips were used to choose the detector's parameters is fixed here
(:data:`TUNING`); the others are test-only.  Used by ``bench/bench_vision.py``.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from pathlib import Path

from pipeline.sim.cockpit.scene import LIGHTS, PYLON_DESIGNS, SCENERY, Environment
from vision.camera import Camera, mount_rotation

DESIGNS = tuple(PYLON_DESIGNS)  # solid, banded, asymmetric
LIGHT_NAMES = tuple(LIGHTS)  # noon, low_sun, overcast, dusk
LENSES = ("fisheye", "pinhole")
SIZE = (1280, 720)
# the parameters were chosen on these three clips only (one per design); every other clip is test-only
TUNING = ("solid-noon-fisheye", "banded-overcast-pinhole", "asymmetric-dusk-fisheye")
SEEDS = (1, 2, 3, 4)  # simulated races (racepath simulate --seed N)
LAP_WINDOWS = {1: (6.0, 29.0), 2: (51.2, 74.2)}  # telemetry s: G2 approach to G7 exit


@dataclass(frozen=True)
class ClipSpec:
    design: str
    light: str
    lens: str
    seed: int
    lap: int
    scenery: str
    visibility_m: float
    vibration_deg: float
    readout_time: float
    bitrate: int | None

    @property
    def name(self) -> str:
        return f"{self.design}-{self.light}-{self.lens}"

    @property
    def tuning(self) -> bool:
        return self.name in TUNING

    def window(self) -> tuple[float, float]:
        return LAP_WINDOWS[self.lap]


def camera_of(lens: str, readout_time: float, size: tuple[int, int] = SIZE) -> Camera:
    """The two lenses: the renderer's 110 deg fisheye, and a 100 deg pinhole with OpenCV's standard
    (barrel) distortion k1 k2 p1 p2 k3, both on the canopy mount of Camera.default."""
    base = Camera.default(size)
    if lens == "fisheye":
        return dataclasses.replace(base, readout_time=readout_time)
    return Camera.from_fov(
        size, 100.0, model="pinhole", dist=[-0.28, 0.09, 0.0005, -0.0004, -0.013],
        rotation=mount_rotation(pitch_deg=-5.0), lever_arm=base.lever_arm, readout_time=readout_time,
    )


def environment_of(spec: ClipSpec) -> Environment:
    light = dict(LIGHTS[spec.light])
    light["visibility_m"] = min(light.get("visibility_m", 9000.0), spec.visibility_m)
    return Environment(
        seed=7 + spec.seed, pylon_style=PYLON_DESIGNS[spec.design], vibration_deg=spec.vibration_deg,
        **SCENERY[spec.scenery], **light,
    )


def all_specs() -> list[ClipSpec]:
    """The 24 clips; the nuisances cycle with the clip's number so that every design, light and lens
    meets each of them."""
    out = []
    for i, (design, light, lens) in enumerate(itertools.product(DESIGNS, LIGHT_NAMES, LENSES)):
        out.append(ClipSpec(
            design, light, lens,
            seed=SEEDS[i % len(SEEDS)],
            lap=1 + (i // 2) % 2,
            scenery=("open_water", "river", "corniche")[i % 3],
            visibility_m=(9000.0, 2500.0, 5000.0)[(i // 3) % 3],  # 2.5 km: a pylon 300 m away keeps 89 % contrast
            vibration_deg=(0.0, 0.15, 0.3)[(i // 2) % 3],
            readout_time=(0.0, 0.02)[(i // 4) % 2] if lens == "pinhole" else (0.0, 0.012)[(i // 5) % 2],
            bitrate=(None, 1_000_000, 2_500_000)[(i // 7 + i) % 3],
        ))
    order = sorted(out, key=lambda s: (not s.tuning, s.name))  # the tuning clips first
    return order


def clip_path(folder: Path, spec: ClipSpec) -> Path:
    return Path(folder) / spec.name / "clip.mp4"


def render_spec(spec: ClipSpec, folder: Path, races: Path, size: tuple[int, int] = SIZE) -> Path:
    """Render one clip; ``size`` other than 1280x720 is for development only (same lens fields)."""
    from pipeline.sim.clip import render_clip

    out = clip_path(folder, spec)
    out.parent.mkdir(parents=True, exist_ok=True)
    start, end = spec.window()
    render_clip(
        Path(races) / f"race_s{spec.seed}", out, size=size, fps=30.0, start=start, end=end,
        camera=camera_of(spec.lens, spec.readout_time, size), env=environment_of(spec), bitrate=spec.bitrate,
    )
    return out
