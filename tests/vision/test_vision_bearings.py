"""Per-frame bearings of identified pylons (vision/bearings.py): the rays, and which frames are used."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from estimation import model
from vision.bearings import DEFAULT_TIP, MAX_SPAN, TIP_MIN_PX, identified_bearings, span
from vision.camera import Camera
from vision.course import Course, PylonDesign, make_gate
from vision.pylon_tracks import GateTrack, PylonObs, PylonTrack

FPS = 30.0
H = 25.0


def _approach(swap_before=None, lean=0.0, size=(1280, 720), design=None, veiled=0.0, camera=None):
    """A straight level approach north at 80 m/s (camera 12 m above the water) to a 14 m gate 240 m ahead;
    obs of both pylons for 3 s.  ``swap_before`` [s]: before then the right track follows another
    object 6 m beside the pylon (a swap).  ``lean``: each axis leans inward by ``lean`` m per m of height (the
    asymmetric cone), measured on every frame as the detector does (slope across the line of sight).
    ``veiled``: the right pylon's lower part of that fraction of the height unseen in every frame (its base
    found at a ring: the sun's glare)."""
    cam = camera or Camera.default(size)
    gate = make_gate("G1", "blue", np.array([[240.0, -7.0], [240.0, 7.0]]), H, np.array([1.0, 0.0]), design=design)
    course = Course({"G1": gate}, ((1, "G1"),))
    t = np.arange(0.0, 2.9, 1.0 / FPS)
    frames = np.arange(len(t))
    pos = np.stack([80.0 * t, np.zeros_like(t), np.full_like(t, -12.0)], axis=1)
    q = model.euler_to_quaternion(0.0, 0.0, 0.0)
    c = pos + model.rotation_body_to_ned(q) @ cam.lever_arm
    tracks = []
    for k, ne in enumerate(gate.pylons):
        obs = []
        for f, ti, ci in zip(frames, t, c, strict=True):
            e = ne + ([0.0, 6.0] if (k == 1 and swap_before is not None and ti < swap_before) else 0.0)
            rel = e - ci[:2]
            rng = np.hypot(*rel)
            tan_base, tan_top = (0.0 - (-ci[2])) / rng, (H + ci[2]) / rng  # elevation of base and top
            inward = (gate.centre - ne) / np.linalg.norm(gate.centre - ne)
            top = e + lean * H * inward
            ends = np.array([[e[0], e[1], 0.0], [top[0], top[1], -H]])
            if k == 1:
                ends[0] = ends[0] + veiled * (ends[1] - ends[0])
            rays = cam.to_camera(ends, pos[f], q)
            perp = np.array([-rel[1], rel[0]]) / rng  # rightwards across the line of sight
            obs.append(PylonObs(int(f), float(ti), "blue", float(np.arctan2(rel[1], rel[0])), float(tan_top),
                                float(tan_base), True, True, 0.9, (0, 0, 1, 1), k,
                                lean=float(lean * inward @ perp),
                                end_rays=rays / np.linalg.norm(rays, axis=1, keepdims=True)))
        tracks.append(PylonTrack(k, "blue", obs))
    window = SimpleNamespace(frames=frames[t >= t[-1] - 0.8])
    cand = SimpleNamespace(gate=GateTrack(tracks[0], tracks[1], "blue", frames, len(frames)), window=window)
    return cam, course, cand, dict(zip(frames.tolist(), t.tolist(), strict=True)), pos, q


def _full_top(b, tip=DEFAULT_TIP):
    """The pylon's top point of an observation (an unresolved tip's middle moved back to the top)."""
    return b.base_ned + (b.top_ned - b.base_ned) / (1.0 - 0.5 * tip) if b.top_sigma_px > 0 else b.top_ned


def test_each_frame_gives_the_rays_to_its_pylon_ends_with_gate_lap_and_side():
    cam, course, cand, times, pos, q = _approach()
    out = identified_bearings([cand], [0], course, cam, times)
    seen = [o.end_rays for tr in (cand.gate.left, cand.gate.right) for o in tr.obs]
    small = sum(span(r[0], r[1]) <= MAX_SPAN for r in seen)  # every frame continues the window's geometry ...
    assert len(out) == small and 0 < small < 2 * len(times)  # ... but the last, near ones look too large
    assert all(span(b.base, b.top) <= MAX_SPAN for b in out)
    for b in out[::17]:
        true = cam.to_camera(np.stack([b.base_ned, _full_top(b)]), pos[b.frame], q)
        true /= np.linalg.norm(true, axis=1, keepdims=True)
        assert np.allclose(b.base, true[0], atol=1e-8) and np.allclose(b.top, true[1], atol=1e-8)
        assert b.gate_id == "G1" and b.lap == 1
        assert np.all(b.rad_per_px > 0) and np.all(b.rad_per_px < 3.0 / cam.K[0, 0])
    left = [b for b in out if b.pylon == 0]
    assert all(b.base_ned[1] < 0 for b in left)  # pylon 0 is the left one (east < 0 flying north)


def test_frames_of_a_track_that_swapped_objects_are_cut():
    cam, course, cand, times, *_ = _approach(swap_before=1.5)
    out = identified_bearings([cand], [0], course, cam, times)
    t = np.array([b.time for b in out])
    assert t.min() >= 1.5 - 1e-9  # nothing before the swap ...
    assert t.min() < 1.6  # ... and everything after it (the chain reaches back to the swap)
    assert identified_bearings([cand], [-1], course, cam, times) == []  # not associated: no bearing


def test_a_leaning_axis_is_seen_at_its_measured_lean_not_as_a_vertical_pylon():
    lean = 2.0 / 25.0  # the asymmetric cone: 2 m inward over 25 m
    cam, course, cand, times, pos, q = _approach(lean=lean)
    out = identified_bearings([cand], [0], course, cam, times)
    assert out
    for b in out[::13]:
        inward = -np.sign(b.base_ned[1])  # towards the gate centre (east = 0)
        assert abs(_full_top(b)[1] - b.base_ned[1] - inward * lean * H) < 0.05  # the top, 2 m in, to 5 cm
        true = cam.to_camera(np.stack([b.base_ned, _full_top(b)]), pos[b.frame], q)
        true /= np.linalg.norm(true, axis=1, keepdims=True)
        assert np.allclose(b.top, true[1], atol=1e-4)


def test_a_white_tip_too_narrow_to_resolve_is_seen_at_its_middle_with_its_half_length_as_sigma():
    # 640x360: the 1 m tip of a 25 m pylon is narrower than two chroma pixels while the pylon is under 100 px
    cam, course, cand, times, pos, q = _approach(size=(640, 360))
    out = identified_bearings([cand], [0], course, cam, times)
    length = np.array([np.linalg.norm(cam.project_camera(np.stack([b.top, b.base]))[0][0]
                                      - cam.project_camera(np.stack([b.top, b.base]))[0][1]) for b in out])
    narrow = 1.0 / H * length < TIP_MIN_PX
    assert narrow.any() and (~narrow).any()
    sig = np.array([b.top_sigma_px for b in out])
    assert np.allclose(sig[narrow], 0.5 * DEFAULT_TIP * length[narrow], rtol=1e-6) and np.all(sig[~narrow] == 0)
    down = np.array([b.top_ned[2] for b in out])
    assert np.allclose(down[narrow], -(1 - 0.5 * DEFAULT_TIP) * H) and np.allclose(down[~narrow], -H)
    # the banded design's coloured top has no tip: the top stays the top, at any size
    banded = PylonDesign(fabric="white", bands=((0.1, 0.2), (0.6, 1.0)), given=True)
    cam, course, cand, times, *_ = _approach(size=(640, 360), design=banded)
    out = identified_bearings([cand], [0], course, cam, times)
    assert out and all(b.top_sigma_px == 0 and b.top_ned[2] == -H for b in out)


def test_a_pylon_measured_short_beside_a_whole_one_is_not_used():
    # the right pylon's lower 40 % veiled in every frame: its size puts it 1.67 x farther than the left one,
    # which the 14 m gate does not allow; the continuity chain cannot see it (it is so from the first frame)
    cam, course, cand, times, *_ = _approach()
    whole = identified_bearings([cand], [0], course, cam, times)
    cam, course, cand, times, *_ = _approach(veiled=0.4)
    out = identified_bearings([cand], [0], course, cam, times)
    assert len(whole) > 100 and len(out) < 0.1 * len(whole)


def test_the_continuity_tolerance_grows_with_the_extrapolation_across_missed_frames():
    """Two frames missed: the extrapolation across the gap (3 frames) has sqrt(26) x the noise of a value,
    consecutive frames sqrt(6).  The pair's azimuth difference before the gap stepped by 25 sigma_az / f is
    25 / sqrt(26) = 4.9 sigma across the gap (kept; the old fixed sqrt(6) made it 10 sigma and cut there)."""
    cam, course, cand, times, *_ = _approach()
    f_px = float(cam.K[0, 0])
    gap = (40, 41)  # both tracks miss these frames
    offset = 25.0 * 1.0 / f_px  # sigma_az_px = 1
    for k, tr in enumerate((cand.gate.left, cand.gate.right)):
        obs = [o for o in tr.obs if o.frame not in gap]
        if k == 1:  # the right pylon's azimuth before the gap: the pair's azimuth difference steps
            obs = [replace(o, azimuth=o.azimuth + offset) if o.frame < gap[0] else o for o in obs]
        tr.obs[:] = obs
    out = identified_bearings([cand], [0], course, cam, times)
    frames = {b.frame for b in out}
    assert min(frames) < gap[0]  # the chain reaches across the gap ...
    assert not frames & set(gap)


def test_the_continuity_tolerance_takes_the_lens_angle_of_a_pixel_where_the_pylons_are():
    """A wide pinhole turned 40 deg right sees the gate 40 deg left of its axis, where a pixel across the
    pylon is ~0.6 / f rad, not 1 / f.  A step of the pair's azimuth difference by 5.5 sigma of that local
    noise's second difference (kept by a tolerance from 1 / f: 3.9 sigma there) cuts the chain; 0.7 of it
    (3.9 sigma) does not."""
    from vision.bearings import pixel_scales
    from vision.camera import mount_rotation

    cam = Camera.from_fov((1280, 720), 120.0, rotation=mount_rotation(0.0, -5.0, 40.0))
    first = {}
    for name, factor in (("step", 5.5), ("small", 0.7 * 5.5)):
        cam_, course, cand, times, *_ = _approach(camera=cam)
        o0, o1 = cand.gate.left.obs[39], cand.gate.right.obs[39]
        k = pixel_scales(cam_, np.array([o0.end_rays[0], o1.end_rays[0]]), np.array([o0.end_rays[1], o1.end_rays[1]]))
        sigma = np.hypot(k[0, :, 0].mean(), k[1, :, 0].mean())  # the azimuth difference's, 1 px per azimuth
        assert sigma < 0.9 * np.sqrt(2.0) / cam_.K[0, 0]  # the case is what it says: finer than 1 / f
        step = factor * np.sqrt(6.0) * sigma
        tr = cand.gate.right
        tr.obs[:] = [replace(o, azimuth=o.azimuth + step) if o.frame < 40 else o for o in tr.obs]
        first[name] = min(b.frame for b in identified_bearings([cand], [0], course, cam_, times))
    assert first["step"] == 40
    assert first["small"] < 40
