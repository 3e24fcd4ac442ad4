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
INSET = 2.5  # [m] the asymmetric cone's inner edge inside the pylon centre (TimingParams.asymmetric_inset)


def _course():
    north = np.array([1.0, 0.0])
    gate = make_gate("G", "blue", np.array([[0.0, -WIDTH / 2], [0.0, WIDTH / 2]]), 25.0, north)
    return Course({"G": gate}, ((1, "G"),))


def _frames(lateral=1.0, gap=(), shrink_left=1.0, asymmetric=False):
    """Per-frame observations of both pylons flying north at SPEED; the left pylon is missing in the frames
    ``gap`` and, while full height, seen ``shrink_left`` times its true size (partly hidden).  ``asymmetric``:
    the centre line of an asymmetric cone leans inward, its visible part's mean 1.1 m inside the pylon far
    away, less when the top has left the image (inside 40 m); its inner edge is a vertical line INSET inside."""
    rng = np.random.default_rng(5)
    out = []
    for k in range(int(0.35 * FPS), int(T_CROSS * FPS) + 1):
        t = k / FPS
        d = SPEED * (T_CROSS - t)
        obs = []
        for side, e in (("L", -WIDTH / 2), ("R", WIDTH / 2)):
            inward = -np.sign(e)
            shift = 1.1 * min(1.0, d / 40.0) if asymmetric else 0.0
            noise = rng.normal(0.0, 3e-4)
            az = np.arctan2(e + inward * shift - lateral, d) + noise
            if abs(az) > np.radians(55.0) or d <= 0 or (side == "L" and k in gap):
                continue
            edge = (float(np.arctan2(e + inward * INSET - lateral, d) + noise), int(inward)) if asymmetric else (
                np.nan, 0)
            full = d > 25.0
            h = PAINTED / d * (shrink_left if side == "L" and full else 1.0)
            obs.append(PylonObs(k, t, "blue", float(az), 0.5 * h, -0.5 * h, full, True, 0.9, (0, 0, 1, 1), len(obs),
                                *edge))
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


def test_an_asymmetric_gate_is_timed_from_its_inner_edges_not_its_leaning_centre_lines():
    frames = _frames(asymmetric=True)
    cands = _passages(frames)
    assert len(cands) == 1 and cands[0].window.inset == INSET
    assert abs(cands[0].fit.t_cross - T_CROSS) < 0.002
    centre_only = [[dataclasses.replace(o, edge_side=0) for o in obs] for obs in frames]
    biased = _passages(centre_only)  # what the centre lines alone give: the leaning axis looks like looming
    assert len(biased) == 1 and abs(biased[0].fit.t_cross - T_CROSS) > 0.005
