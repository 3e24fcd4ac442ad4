"""Pylon tracks across frames, and pairs of tracks that are one gate.

Tracking works in the level-frame azimuth of each pylon (vision.geometry): the
aircraft's roll and pitch do not move it, only the flight does.  Pairing: two pylons
at horizontal distances d1, d2 (from their angular heights and the known pylon
height) and azimuth separation dbeta are a gate only if their ranges agree and the
chord ``2 d sin(dbeta / 2)`` at their mean range is one of the track's gate widths.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vision.params import TrackerParams


@dataclass(frozen=True)
class PylonObs:
    frame: int
    time: float  # [s] telemetry clock (rolling-shutter corrected for the blob's centre row)
    colour: str
    azimuth: float  # [rad] level frame
    tan_top: float
    tan_base: float
    full_height: bool
    usable: bool  # bearing unbiased (not side-clipped)
    confidence: float
    box: tuple[float, float, float, float]
    detection: int  # index of the detection within its frame
    tan_mid: float = 0.0  # mean elevation tangent of the centre-line points ``azimuth`` averages
    lean: float = 0.0  # d azimuth / d tan(elevation) along the centre line (vision.geometry.PylonBearing.lean)
    end_rays: np.ndarray | None = None  # (2, 3) camera-frame rays to the base and top (vision.geometry.PylonBearing)

    @property
    def angular_height(self) -> float:
        return self.tan_top - self.tan_base


@dataclass
class PylonTrack:
    id: int
    colour: str
    obs: list[PylonObs] = field(default_factory=list)

    @property
    def last(self) -> PylonObs:
        return self.obs[-1]

    def predict(self, frame: int) -> tuple[float, float]:
        """Predicted azimuth at ``frame`` (linear in the last two observations) and the predicted change."""
        a = self.obs[-1]
        if len(self.obs) < 2:
            return a.azimuth, 0.0
        b = self.obs[-2]
        rate = _wrap(a.azimuth - b.azimuth) / max(a.frame - b.frame, 1)
        change = rate * (frame - a.frame)
        return a.azimuth + change, abs(change)

    def frames(self) -> np.ndarray:
        return np.array([o.frame for o in self.obs])


def _wrap(a):
    return np.angle(np.exp(1j * np.asarray(a))) if np.ndim(a) else float(np.angle(np.exp(1j * a)))


def range_consistent(prev: PylonObs, new: PylonObs, height: float, p: TrackerParams) -> bool:
    """Whether ``new`` can be the same pylon as ``prev`` by range.  The range from the angular height is an
    upper bound for a pylon cut by the image edge or seen in part, and between two frames dt apart the range
    changes by at most ``p.max_speed`` x dt: a whole pylon cannot be farther than a cut one's bound allows,
    nor a cut one's bound nearer than a whole one's range allows (3 sigma of the range's relative error on
    top).  Two whole sightings: within ``p.max_size_ratio`` per frame apart, compounded over a gap - a pylon
    partly hidden in a banked approach looks whole at up to ~10x its range (measured on the demo race's
    G9 of lap 2: 615 m, then 54 m four frames later), so their sizes cannot tell two pylons apart."""
    if prev.full_height and new.full_height:
        ratio = max(new.angular_height, 1e-9) / max(prev.angular_height, 1e-9)
        limit = p.max_size_ratio ** max(new.frame - prev.frame, 1)
        return 1.0 / limit <= ratio <= limit
    if not prev.full_height and not new.full_height:  # two upper bounds: no test
        return True
    reach = p.max_speed * abs(new.time - prev.time)
    slack = 1.0 + 3.0 * p.range_sigma_rel
    r_prev, r_new = height / max(prev.angular_height, 1e-9), height / max(new.angular_height, 1e-9)
    if new.full_height:  # prev is an upper bound
        return r_new <= r_prev * slack + reach
    return r_new * slack >= r_prev - reach  # new is an upper bound


def range_follows(prev: PylonObs, new: PylonObs, height: float, p: TrackerParams) -> bool:
    """Whether two whole sightings' ranges differ by no more than the aircraft can fly between them
    (``p.max_speed`` x dt) plus 3 sigma of the range's relative error: the continuation physics allows
    without the excuse :func:`range_consistent` grants a partly hidden pylon.  True when either is cut."""
    if not (prev.full_height and new.full_height):
        return True
    r_prev, r_new = height / max(prev.angular_height, 1e-9), height / max(new.angular_height, 1e-9)
    return abs(r_new - r_prev) <= p.max_speed * abs(new.time - prev.time) + 3.0 * p.range_sigma_rel * max(r_prev, r_new)


def build_tracks(frames_obs: list[list[PylonObs]], p: TrackerParams, height: float = 25.0) -> list[PylonTrack]:
    """Greedy nearest-azimuth association, frame after frame (observations grouped per frame, in order);
    ``height`` [m]: the pylons' (ranges from angular heights, :func:`range_consistent`).  A sighting that
    two tracks may take goes first to the one whose range it follows physically (:func:`range_follows`),
    then to the nearer in azimuth: before, a far pylon's young track (790 m, two frames, a wide gate from
    its fast azimuth change) took the near pylon of a passage (46 m, 67 frames) four frames later, and the
    passage was lost (asymmetric-dusk-pinhole, G7 lap 2)."""
    active: list[PylonTrack] = []
    done: list[PylonTrack] = []
    next_id = 0
    for obs in frames_obs:
        if not obs:
            continue
        frame = obs[0].frame
        still = []
        for t in active:
            (still if frame - t.last.frame <= p.max_gap_frames + 1 else done).append(t)
        active = still
        pairs = []
        for ti, t in enumerate(active):
            pred, change = t.predict(frame)
            gate = p.max_bearing_jump + 0.6 * change
            for oi, o in enumerate(obs):
                if o.colour != t.colour:
                    continue
                jump = abs(_wrap(o.azimuth - pred))
                if jump > gate:
                    continue
                if not range_consistent(t.last, o, height, p):
                    continue
                pairs.append((not range_follows(t.last, o, height, p), jump / gate, ti, oi))
        pairs.sort()
        used_t, used_o = set(), set()
        for _, _, ti, oi in pairs:
            if ti in used_t or oi in used_o:
                continue
            active[ti].obs.append(obs[oi])
            used_t.add(ti)
            used_o.add(oi)
        for oi, o in enumerate(obs):
            if oi not in used_o:
                active.append(PylonTrack(next_id, o.colour, [o]))
                next_id += 1
    return sorted(done + active, key=lambda t: t.id)


@dataclass(frozen=True)
class GateTrack:
    """Two pylon tracks seen as one gate: ``left`` has the smaller azimuth (seen from the approach)."""

    left: PylonTrack
    right: PylonTrack
    colour: str
    frames: np.ndarray  # common frames
    consistent: int  # common frames whose law-of-cosines width matches a gate width


def _common(a: PylonTrack, b: PylonTrack):
    fa = {o.frame: o for o in a.obs}
    return [(fa[o.frame], o) for o in b.obs if o.frame in fa]


def pair_width(
    o1: PylonObs, o2: PylonObs, height: float, max_width: float = np.inf, range_sigma_rel: float = 0.1
) -> tuple[float, bool]:
    """Gate width [m] of two pylons: chord 2 d sin(dbeta / 2) at their mean range d from the angular
    heights (the law of cosines with d1 = d2: the difference of two noisy ranges would dominate it),
    and whether it is exact (both seen full height); inf when the ranges differ by more than the widest
    gate plus 3 sigma of the range difference (triangle inequality: two pylons ``w`` apart are at ranges
    differing by at most ``w``, however obliquely the gate is approached).  Such a frame is no evidence
    either way in ``pair_tracks``: a pylon partly hidden (canopy frame, wing in a bank) or merged with a
    far one looks full height with a wrong size, while its azimuth stays exact."""
    d1, d2 = height / max(o1.angular_height, 1e-9), height / max(o2.angular_height, 1e-9)
    exact = o1.full_height and o2.full_height
    if exact and abs(d1 - d2) > max_width + 3.0 * range_sigma_rel * float(np.hypot(d1, d2)):
        return float("inf"), True
    dbeta = abs(_wrap(o2.azimuth - o1.azimuth))
    return float(2.0 * 0.5 * (d1 + d2) * np.sin(0.5 * dbeta)), exact


def pair_tracks(
    tracks: list[PylonTrack], widths: dict[str, tuple[float, float]], height: float, p: TrackerParams,
    exclusive: bool = True,
) -> list[GateTrack]:
    """Pairs of same-colour tracks that behave as one gate, best first; each track in at most one pair
    when ``exclusive`` (else every consistent pair: a track broken in two pairs with both halves of its
    gate partner, and only the pair that lasts to the gate times the passage).

    ``widths[colour] = (min, max)`` gate width of that colour [m].  A common frame is consistent
    when the width is within tolerance of that range (pylons cut by the image edge: their
    range from height is an upper bound, so only "not too wide" is checked on the upper side).
    """
    scored = []
    for i, a in enumerate(tracks):
        for b in tracks[i + 1 :]:
            if a.colour != b.colour or a.colour not in widths:
                continue
            common = _common(a, b)
            if len(common) < 2:
                continue
            lo, hi = widths[a.colour]
            lo, hi = lo * (1.0 - p.width_tolerance), hi * (1.0 + p.width_tolerance)
            good = bad = 0
            for oa, ob in common:
                if abs(_wrap(ob.azimuth - oa.azimuth)) < 1e-3:
                    bad += 1
                    continue
                w, exact = pair_width(oa, ob, height, hi, p.range_sigma_rel)
                if not np.isfinite(w):
                    continue  # ranges from heights disagree: one pylon partly hidden or cut; no evidence either way
                if exact:
                    good += lo <= w <= hi
                    bad += not lo <= w <= hi
                else:
                    # cut pylons: both ranges over-estimated, dbeta exact: w can only be too large
                    good += w >= lo
                    bad += w < lo
            if good >= 2 and good >= 2 * bad:
                scored.append((good - bad, len(common), a, b, common, good))
    scored.sort(key=lambda s: (-s[0], -s[1]))
    used: set[int] = set()
    out = []
    for _, _, a, b, common, good in scored:
        if exclusive and (a.id in used or b.id in used):
            continue
        used.update((a.id, b.id))
        # left = smaller azimuth, decided on the common frames (sign of the mean separation)
        sep = np.mean([_wrap(ob.azimuth - oa.azimuth) for oa, ob in common])
        left, right = (a, b) if sep > 0 else (b, a)
        out.append(GateTrack(left, right, a.colour, np.array([oa.frame for oa, _ in common]), good))
    return out
