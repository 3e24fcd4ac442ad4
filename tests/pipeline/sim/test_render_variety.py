"""Guards of the renderer's variety: pylon designs, lights, rolling shutter, vibration, bit rate."""

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.sim.cockpit.pose import vibration
from pipeline.sim.cockpit.renderer import Renderer
from pipeline.sim.cockpit.scene import LIGHTS, PYLON_DESIGNS, Environment, Pylons
from pipeline.sim.cockpit.video import H264Writer
from vision.camera import BODY_FROM_CV, Camera

PLAIN = Environment(texture_resolution_m=8.0, boats=0, noise_dn=0.0, canopy=False, glare=False, vignetting=0.0,
                    visibility_m=1e9)
CAM = Camera.from_fov((320, 240), 60.0, rotation=BODY_FROM_CV)
LEVEL = Rotation.identity().as_quat(scalar_first=True)
EYE = np.array([0.0, 0.0, -12.5])  # camera at mid-pylon height: both edges of a pylon seen side-on


def _gate(design):
    """One gate 60 m ahead, pylons 14 m apart, both blue."""
    p = Pylons(np.array([[60.0, -7.0, 0.0], [60.0, 7.0, 0.0]]), 25.0, ("blue", "blue"), ("G", "G"), [0, 1])
    return Renderer(CAM, p, dataclasses.replace(PLAIN, pylon_style=PYLON_DESIGNS[design]))


def _edges(id_buffer, k):
    """Per image row covered by pylon k: its first and last column."""
    rows = np.nonzero((id_buffer == k).any(axis=1))[0]
    first = np.array([np.nonzero(id_buffer[r] == k)[0][0] for r in rows])
    last = np.array([np.nonzero(id_buffer[r] == k)[0][-1] for r in rows])
    return rows, first, last


def test_asymmetric_cone_keeps_its_inner_edge_vertical_and_inclines_the_outer_one():
    _, ids, *_ = _gate("asymmetric").scene(EYE, LEVEL)
    rows, first, last = _edges(ids, 0)  # the left pylon: its inner edge is its right one
    inner, outer = np.polyfit(rows, last, 1)[0], np.polyfit(rows, first, 1)[0]
    # outer edge: 2.2 m of taper over 25 m -> ~0.088 px/row at this scale; inner: straight up (pixel rounding)
    assert abs(inner) < 0.01 and outer < -0.05
    _, ids_sym, *_ = _gate("solid").scene(EYE, LEVEL)
    rows, first, last = _edges(ids_sym, 0)
    assert np.polyfit(rows, last, 1)[0] > 0.02  # a symmetric cone tapers on both sides


def test_banded_design_is_mostly_white_and_solid_mostly_colour():
    white = {}
    for design in ("solid", "banded"):
        image, ids, *_ = _gate(design).scene(EYE, LEVEL)
        px = image[ids == 0]
        white[design] = float(np.mean(np.min(px, axis=1) > 0.5))  # bright in every channel: white fabric
    assert white["banded"] > 0.4 > 0.2 > white["solid"]


def test_lights_change_the_scene_brightness_as_stated():
    means = {}
    for name, over in LIGHTS.items():
        env = dataclasses.replace(PLAIN, **{k: v for k, v in over.items() if k != "glare"})
        r = Renderer(CAM, Pylons.none(), env)
        means[name] = float(r.render(np.array([0.0, 0.0, -50.0]), LEVEL).image.mean())
    assert means["dusk"] < 0.7 * min(means["noon"], means["overcast"])


def test_rolling_shutter_with_a_still_pose_draws_the_global_shutter_frame():
    cam = dataclasses.replace(CAM, readout_time=0.02)
    r = Renderer(cam, _gate("solid").pylons, PLAIN)
    offsets = r.band_offsets()
    assert offsets.size > 1 and np.all(np.diff(offsets) > 0) and offsets[-1] < 0.02
    still = (np.repeat(EYE[None], offsets.size, 0), np.repeat(LEVEL[None], offsets.size, 0))
    a, b = r.render(EYE, LEVEL), r.render(EYE, LEVEL, band_poses=still)
    assert np.array_equal(a.image, b.image)
    # yawing during the readout: the lower rows see the pylons further left (scene moves right-to-left)
    yaw = Rotation.from_euler("z", (offsets * 2.0)[:, None]).as_quat(scalar_first=True)  # 2 rad/s
    skew = r.render(EYE, LEVEL, band_poses=(still[0], yaw))
    _, ids, *_ = r.scene(EYE, LEVEL, [(int(r0), int(r1), EYE, q) for r0, r1, q in
                                      zip(np.linspace(0, 240, offsets.size + 1)[:-1].round().astype(int),
                                          np.linspace(0, 240, offsets.size + 1)[1:].round().astype(int), yaw,
                                          strict=True)])
    rows, first, _ = _edges(ids, 0)
    assert np.polyfit(rows, first, 1)[0] < -0.05 and skew.image.shape == a.image.shape


def test_vibration_jitters_the_camera_with_the_stated_rms_and_none_by_default():
    t = np.arange(900) / 30.0
    q = vibration(t, dataclasses.replace(PLAIN, vibration_deg=0.3))
    angle = np.degrees(np.linalg.norm(Rotation.from_quat(q, scalar_first=True).as_rotvec(), axis=1))
    per_axis_rms = np.sqrt(np.mean(angle**2) / 3.0)
    assert 0.25 < per_axis_rms < 0.35
    assert np.allclose(vibration(t, PLAIN), [1.0, 0.0, 0.0, 0.0])


def test_bit_rate_option_caps_the_file_size(tmp_path):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (240, 320, 3), dtype=np.uint8) for _ in range(30)]
    with H264Writer(tmp_path / "a.mp4", 30.0, (320, 240), bitrate=200_000) as w:
        for f in frames:
            w.write(f)
    size_bits = 8 * (tmp_path / "a.mp4").stat().st_size
    assert size_bits < 2.0 * 200_000  # one second of noise at 200 kbit/s (container overhead allowed)


def test_other_hues_paint_a_gate_colour_with_another_paint():
    from pipeline.sim.cockpit.scene import PAINT

    solid = PYLON_DESIGNS["solid"]
    other = dataclasses.replace(solid, hues=(("blue", "cyan_blue"),))
    mid = 32  # half the height: the fabric, between the white rings
    assert np.allclose(other.paint_table("blue", 64)[mid], PAINT["cyan_blue"])
    assert np.allclose(solid.paint_table("blue", 64)[mid], PAINT["blue"])
    assert np.allclose(other.paint_table("red", 64), solid.paint_table("red", 64))  # red keeps its own paint
    assert other.to_dict()["hues"] == [["blue", "cyan_blue"]] and solid.to_dict()["hues"] == []
