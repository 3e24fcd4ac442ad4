"""Tracks and gate pairs on exact approach geometry: broken tracks and mis-sized pylons still give the passage."""

import dataclasses

import numpy as np

from vision.camera import Camera
from vision.course import Course, make_gate
from vision.pylon_tracks import PylonObs
from vision.stage import VisionParams, find_candidates

FPS = 30.0
WIDTH = 14.0
SPEED = 90.0
T_CROSS = 2.0  # camera crossing of the gate line at north 0 [s]
PAINTED = 25.0  # the whole pylon: the height pair_tracks works with (vision.stage)


def _course():
    north = np.array([1.0, 0.0])
    gate = make_gate("G", "blue", np.array([[0.0, -WIDTH / 2], [0.0, WIDTH / 2]]), 25.0, north)
    return Course({"G": gate}, ((1, "G"),))


def _frames(lateral=1.0, gap=(), shrink_left=1.0):
    """Per-frame observations of both pylons flying north at SPEED; the left pylon is missing in the frames
    ``gap`` and, while full height, seen ``shrink_left`` times its true size (partly hidden)."""
    rng = np.random.default_rng(5)
    out = []
    for k in range(int(0.35 * FPS), int(T_CROSS * FPS) + 1):
        t = k / FPS
        d = SPEED * (T_CROSS - t)
        obs = []
        for side, e in (("L", -WIDTH / 2), ("R", WIDTH / 2)):
            az = np.arctan2(e - lateral, d) + rng.normal(0.0, 3e-4)
            if abs(az) > np.radians(55.0) or d <= 0 or (side == "L" and k in gap):
                continue
            full = d > 25.0
            h = PAINTED / d * (shrink_left if side == "L" and full else 1.0)
            obs.append(PylonObs(k, t, "blue", float(az), 0.5 * h, -0.5 * h, full, True, 0.9, (0, 0, 1, 1), len(obs)))
        out.append(obs)
    return out


def _passages(frames):
    return find_candidates(frames, _course(), Camera.default(), FPS, True, VisionParams())


def test_unbroken_approach_gives_one_passage_at_the_crossing():
    cands = _passages(_frames())
    assert len(cands) == 1 and abs(cands[0].fit.t_cross - T_CROSS) < 0.01  # the 10 ms


def test_a_pylon_track_broken_mid_approach_still_times_the_passage_once():
    frames = _frames(gap=range(42, 48))  # 6 missing frames > max_gap_frames: the left track breaks in two
    cands = _passages(frames)
    assert len(cands) == 1 and abs(cands[0].fit.t_cross - T_CROSS) < 0.01


def test_a_partly_hidden_pylon_with_a_wrong_size_still_pairs():
    cands = _passages(_frames(shrink_left=0.3))  # its range from height 3x too far: triangle inequality broken
    assert len(cands) == 1 and abs(cands[0].fit.t_cross - T_CROSS) < 0.01


def test_a_passage_misfitting_the_clips_typical_residual_is_dropped_and_counted():
    from collections import Counter
    from types import SimpleNamespace

    from vision.stage import _consistent

    def cand(rms_px):
        return SimpleNamespace(fit=SimpleNamespace(rms_residual=rms_px / 323.7))

    rejected = Counter()
    clip = [cand(3.1), cand(2.9), cand(3.4), cand(10.0), cand(4.3)]  # the 640x360 race's spread, one 10 px misfit
    kept = _consistent(clip, VisionParams().timing.max_misfit_ratio, rejected)
    assert kept == [clip[0], clip[1], clip[2], clip[4]] and rejected["misfit"] == 1
    assert _consistent(clip[2:4], 2.0, rejected) == clip[2:4]  # two passages: no median to judge by


def _leaning_frames(h=19.0, lean=2.0 / 25.0, up=0.1745, down=0.6109):  # up, down [rad]: 10 and 35 deg
    """The asymmetric cone as the camera sees it, from its geometry: each pylon's axis leans inward by
    ``lean`` m per m of height (base radius 2.5 m to top radius 0.5 m over 25 m); the camera at height ``h``
    sees the part of it within +-``half_fov_v`` of its horizon, the centre line 12 points over that part.
    Per frame: the mean azimuth of those points, their mean elevation tangent and the slope of azimuth
    against it (what vision.geometry measures).  No inner edge is given."""
    rng = np.random.default_rng(7)
    out = []
    for k in range(int(0.35 * FPS), int(T_CROSS * FPS) + 1):
        t = k / FPS
        d = SPEED * (T_CROSS - t)
        obs = []
        for e in (-WIDTH / 2, WIDTH / 2):
            if d <= 0:
                continue
            z = np.linspace(max(0.0, h - d * np.tan(down)), min(25.0, h + d * np.tan(up)), 12)
            lat = e - np.sign(e) * lean * z - 1.0  # camera 1 m right of the gate centre
            az = np.arctan2(lat, d)
            tan_el = (z - h) / np.hypot(lat, d)
            if abs(az.mean()) > np.radians(55.0):
                continue
            x = tan_el - tan_el.mean()
            slope = float(x @ (az - az.mean()) / (x @ x))
            full = h - d * np.tan(down) <= 0.0 and h + d * np.tan(up) >= 25.0
            obs.append(PylonObs(k, t, "blue", float(az.mean() + rng.normal(0.0, 3e-4)), float(tan_el.max()),
                                float(tan_el.min()), full, True, 0.9, (0, 0, 1, 1), len(obs), float(tan_el.mean()),
                                slope))
        out.append(obs)
    return out


def test_a_leaning_pylon_axis_is_timed_at_the_camera_height_not_at_its_visible_parts_mean():
    frames = _leaning_frames()
    cands = _passages(frames)
    assert len(cands) == 1 and abs(cands[0].fit.t_cross - T_CROSS) < 0.002
    # without the lean (the mean of the visible part): the drift of that mean looks like looming
    plain = [[dataclasses.replace(o, lean=0.0) for o in obs] for obs in frames]
    biased = _passages(plain)
    assert len(biased) == 1 and abs(biased[0].fit.t_cross - T_CROSS) > 0.004
    # a vertical pylon (no lean) is timed as before
    vertical = _passages(_leaning_frames(lean=0.0))
    assert len(vertical) == 1 and abs(vertical[0].fit.t_cross - T_CROSS) < 0.002


def test_a_far_pylon_next_to_where_a_near_one_left_the_image_does_not_continue_its_track():
    from vision.params import TrackerParams
    from vision.pylon_tracks import range_consistent

    frames = _frames(lateral=-3.0)  # 3 m left of the centre: the right pylon leaves the image first
    # after the right pylon leaves the image (cut, range <= 27 m), a far pylon of the same colour 750 m away
    # (another gate, seen whole) shows just beside where it left, while the left pylon is still in view:
    # measured on the tuning clip solid-noon-fisheye, where it joined the near pylon's track and timed G2
    # +48 ms late (here the old tracker: +13 ms)
    last = max(k for k, obs in enumerate(frames) if any(o.azimuth > 0 for o in obs))
    az = max(o.azimuth for o in frames[last] if o.azimuth > 0) + 0.01
    for k in range(last + 1, len(frames)):
        f = frames[k][0].frame if frames[k] else frames[last][0].frame + (k - last)
        frames[k] = frames[k] + [PylonObs(f, f / FPS, "blue", az, 0.5 * 25.0 / 750.0, -0.5 * 25.0 / 750.0, True, True,
                                          0.9, (0, 0, 1, 1), len(frames[k]))]
    cands = _passages(frames)
    assert len(cands) == 1 and abs(cands[0].fit.t_cross - T_CROSS) < 0.004
    p = TrackerParams()
    near_cut = PylonObs(0, 0.0, "blue", 0.4, 0.5, -0.43, False, True, 0.9, (0, 0, 1, 1), 0)  # <= 27 m
    far = dataclasses.replace(near_cut, time=0.1, tan_top=0.011, tan_base=-0.022, full_height=True)  # 757 m
    assert not range_consistent(near_cut, far, 25.0, p) and range_consistent(far, far, 25.0, p)
    assert range_consistent(near_cut, dataclasses.replace(far, tan_top=0.5, tan_base=-0.5), 25.0, p)
    # a whole pylon 250 m away, then a cut one whose range is at most 25 m a tenth of a second later: not it
    whole = dataclasses.replace(far, time=0.0, tan_top=0.05, tan_base=-0.05)
    assert not range_consistent(whole, dataclasses.replace(near_cut, time=0.1, tan_top=0.5, tan_base=-0.5), 25.0, p)


def test_a_partly_hidden_pylon_that_looked_far_still_continues_its_track_when_seen_whole():
    from vision.params import TrackerParams
    from vision.pylon_tracks import range_consistent

    # measured on the demo race's G9 of lap 2 (banked approach): the pylon partly hidden looks whole at
    # 186 m, then four frames later whole at 54 m - its size cannot tell it from another pylon, so two whole
    # sightings are only held to the size ratio per frame (compounded over the gap)
    p = TrackerParams()
    hidden = PylonObs(2401, 79.663, "blue", 2.962, 0.067, -0.067, True, True, 0.9, (0, 0, 1, 1), 0)
    whole = dataclasses.replace(hidden, frame=2405, time=79.797, tan_top=0.234, tan_base=-0.234)
    assert range_consistent(hidden, whole, 25.0, p)
    assert not range_consistent(hidden, dataclasses.replace(whole, frame=2402, time=79.697), 25.0, p)  # 1 frame


def test_the_tracks_asymmetric_design_gives_the_lean_when_the_frames_do_not_measure_it():
    from vision.course import PylonDesign

    frames = [[dataclasses.replace(o, lean=0.0) for o in obs] for obs in _leaning_frames()]  # slopes not measured
    gate = _course().gates["G"]
    design = PylonDesign("asymmetric", 5.0, 1.0, "colour", (), True)  # axis 2 m inward over 25 m
    course = Course({"G": dataclasses.replace(gate, design=design)}, ((1, "G"),))
    cands = find_candidates(frames, course, Camera.default(), FPS, True, VisionParams())
    assert len(cands) == 1 and abs(cands[0].fit.t_cross - T_CROSS) < 0.002
    assert abs(_passages(frames)[0].fit.t_cross - T_CROSS) > 0.004  # the default design: measured (here 0)


def test_a_near_pylons_sighting_continues_its_own_track_not_a_far_pylons_young_one():
    from vision.params import TrackerParams
    from vision.pylon_tracks import build_tracks

    # measured on asymmetric-dusk-pinhole (G7 lap 2, frames 630-655): the near pylon tracked for 25 frames
    # (64 -> 46 m, azimuth 178 deg with 1 deg of jitter); a far pylon of another gate (760-790 m) seen in two
    # frames, its azimuth moving 2 deg a frame towards the near one's.  Four frames later its track's wide
    # gate (from that fast change) made it the nearer match in gate units for the near pylon's next sighting,
    # whose range it cannot follow (790 -> 43 m in 0.13 s): the near track ended and the passage was lost
    def obs(frame, az_deg, rng):
        h = 25.0 / rng
        return PylonObs(frame, frame / FPS, "red", float(np.radians(az_deg)), 0.5 * h, -0.5 * h, True, True, 0.9,
                        (0, 0, 1, 1), 0)

    near = {k: 178.0 + 0.5 * (-1) ** k for k in range(630, 653)} | {653: 176.7, 654: 178.4}
    frames = []
    for k in range(630, 656):
        f = [obs(k, near[k], 64.0 - 18.0 * (k - 630) / 24.0)] if k in near else [obs(k, 176.2, 42.8)]
        if k in (650, 651):
            f.append(obs(k, 169.4 + 2.1 * (k - 650), 760.0 + 30.0 * (k - 650)))
        frames.append(f)
    tracks = build_tracks(frames, TrackerParams(), 25.0)
    long = max(tracks, key=lambda t: len(t.obs))
    assert len(long.obs) == 26 and long.obs[-1].frame == 655  # the near pylon's track goes on
    assert sorted(len(t.obs) for t in tracks) == [2, 26]


def _laps(noise):
    """Three approaches to one gate (laps 4 s apart), bearing noise ``noise[i]`` [rad] on the i-th."""
    rng = np.random.default_rng(7)
    out = []
    for lap, sigma in enumerate(noise):
        t0 = 4.0 * lap
        for k in range(int(1.2 * FPS), int(T_CROSS * FPS) + 1):
            t = k / FPS
            d = SPEED * (T_CROSS - t)
            obs = []
            for e in (-WIDTH / 2, WIDTH / 2):
                az = np.arctan2(e - 1.0, d) + rng.normal(0.0, sigma)
                if abs(az) > np.radians(55.0) or d <= 0:
                    continue
                h = PAINTED / d
                obs.append(PylonObs(k + int(4 * FPS) * lap, t + t0, "blue", float(az), 0.5 * h, -0.5 * h, d > 25.0,
                                    True, 0.9, (0, 0, 1, 1), len(obs)))
            out.append(obs)
    return out


def test_the_misfit_test_applies_only_where_the_bearings_share_one_noise():
    """With the AHRS the bearings of a clip share its pixel noise: a passage fitting worse than twice the clip's
    typical one mixes two objects and is dropped.  Without it the level frame is the roll estimated per frame
    (worse in banked approaches: 1.6-12 mrad measured on one clip's true passages), so there is no common noise
    to judge by: all three are kept (before, the third was dropped without telemetry too)."""
    gate = make_gate("G", "blue", np.array([[0.0, -WIDTH / 2], [0.0, WIDTH / 2]]), 25.0, np.array([1.0, 0.0]))
    course = Course({"G": gate}, ((1, "G"), (2, "G"), (3, "G")))
    frames = _laps([3e-4, 3e-4, 1e-2])  # 0.1, 0.1 and 3 px at the 640 px lens (a misfit: > 2 px)
    with_ahrs = find_candidates(frames, course, Camera.default(), FPS, True, VisionParams())
    without = find_candidates(frames, course, Camera.default(), FPS, False, VisionParams())
    assert len(with_ahrs) == 2 and len(without) == 3
