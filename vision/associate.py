"""Which gate of which lap each detected passage is: an order-preserving alignment.

The race is a known sequence of (lap, gate) slots (Course.sequence); the video gives
a time-ordered list of passage candidates, each with its pylon colour and, when
telemetry is given, the AHRS heading and a GPS position at the passage time.  A
dynamic programme aligns the two in order, so that

- a slot takes at most one candidate (never two passages of one gate in one lap),
- a slot without a candidate is a gap (a missed gate is not invented),
- a candidate that fits no slot is dropped (a false detection),
- a candidate only fits a slot of its colour, whose flight direction agrees with the
  AHRS heading (when known), and consecutive matches are at least the straight-line
  gate distance apart at the maximum speed,
- GPS (when given) adds a robust log-likelihood of the distance to the gate: GPS is
  jammed near gates, so a far GPS fix costs at most a bounded amount,
- with the telemetry's time span [t_start, t_end], laps can be told apart (every lap
  passes the same gates at the same places) by how much course the log leaves before
  and after a passage.  If the log starts before the race, a slot at time t is at most
  max_speed * (t - t_start) of straight-line course from the race's first slot; if it
  ends after the race, the course left after it is at most max_speed * (t_end - t).
  Whether the log covers the race's start and end is not something a log states: a
  log may start and end anywhere on the course (cropped around a passage, a logger
  started late).  So each bound is a hypothesis about the log (both, only the start,
  only the end, neither), the alignment is made under each, and the most constrained
  hypothesis is kept unless a less constrained one explains the passages better, by
  more than the tie-break below (which only orders equal alignments): a bound is kept
  as long as the passages do not contradict it.  A log cropped around one passage
  contradicts both (its gate cannot be reached from the race's start in the log's few
  seconds), so the passage gets its gate, in the earliest lap that fits (nothing else
  in such a log tells the lap),
- between consecutive matches on a leg without a maneuver, the distance flown (speed x
  time) is close to the straight-line gate distance (RBAR legs are nearly straight): a
  Gaussian cost on their ratio, so that a passage is not given to a nearer gate it
  would have needed twice the time to reach; on every leg, maneuver or not, the distance
  flown is at least the course between the two gates (through the gates between them):
  the same Gaussian cost below a ratio of 1, so that a passage is not given to a farther
  gate it could not have reached at its measured speed,
- without telemetry (no ``span``) nothing tells where in the race the video starts or
  ends (an excerpt of lap 2 looks like one of lap 1, and the first frames may be anywhere
  on the course): the slots before the first match and after the last are not counted as
  missed gates; only gaps between matches are, and the gates are placed by colour and by
  the distances flown between the passages,
- among equal alignments the earliest slots win (a tie-break of 1e-3 per slot).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vision.course import Course


@dataclass(frozen=True)
class AssociationParams:
    reward_match: float = 6.0  # score of explaining a candidate by a slot [log-likelihood units]
    cost_skip_slot: float = 3.0  # a gate of the sequence without passage (missed)
    cost_drop_candidate: float = 4.0  # a candidate explained by no gate (false detection)
    max_speed: float = 120.0  # [m/s] fastest plausible ground speed between gates (RBAR ~ 100 m/s)
    max_heading_error: float = np.radians(50.0)  # [rad] AHRS heading vs gate flight direction at passage
    gps_sigma: float = 15.0  # [m] GPS scatter near gates (jamming inflates it; the term is bounded)
    gps_cost_cap: float = 4.0  # bound on the GPS term, so jammed GPS cannot veto a passage
    leg_ratio: float = 1.1  # flown / straight-line distance of a leg without maneuver (gentle curves)
    leg_ratio_sigma: float = 0.15  # its spread
    leg_cost_cap: float = 12.0  # bound on the leg term (a bad speed estimate cannot veto the sequence)


@dataclass(frozen=True)
class Candidate:
    time: float  # [s] telemetry clock
    colour: str
    heading: float = np.nan  # AHRS track heading at the passage [rad from north], NaN if unknown
    gps: np.ndarray | None = None  # (2,) GPS north/east at the passage [m], None if unknown
    speed: float = np.nan  # [m/s] ground speed at the passage (looming fit), NaN if unknown


def _match_score(c: Candidate, gate, p: AssociationParams) -> float:
    if c.colour != gate.colour:
        return -np.inf
    score = p.reward_match
    if np.isfinite(c.heading):
        err = np.arctan2(np.sin(c.heading - np.arctan2(gate.normal[1], gate.normal[0])),
                         np.cos(c.heading - np.arctan2(gate.normal[1], gate.normal[0])))
        if abs(err) > p.max_heading_error:
            return -np.inf
    if c.gps is not None and np.all(np.isfinite(c.gps)):
        dist2 = float(np.sum((np.asarray(c.gps) - gate.centre) ** 2))
        score -= min(0.5 * dist2 / p.gps_sigma**2, p.gps_cost_cap)
    return score


def associate(
    candidates: list[Candidate],
    course: Course,
    params: AssociationParams | None = None,
    span: tuple[float, float] | None = None,
) -> list[int]:
    """Slot index into ``course.sequence`` for each candidate (time-ordered), or -1 if dropped.
    ``span``: (t_start, t_end) of the telemetry when known [s]."""
    p = params or AssociationParams()
    m, k = len(candidates), len(course.sequence)
    if m == 0 or k == 0:
        return [-1] * m
    times = np.array([c.time for c in candidates])
    if np.any(np.diff(times) < 0):
        raise ValueError("candidates must be time-ordered")
    gates = [course.gates[g] for _, g in course.sequence]
    centres = np.array([g.centre for g in gates])
    hop = np.r_[0.0, np.linalg.norm(np.diff(centres, axis=0), axis=1)]
    along = np.cumsum(hop)  # straight-line course distance to each slot [m]
    turn = np.cumsum([g.maneuver_after is not None for g in gates])  # maneuvers passed up to each slot
    # a looming fit without the AHRS heading trades heading rate against speed (measured up to 144 m/s at a true
    # 90): no race is flown faster than max_speed, so a faster fit says max_speed
    speeds = np.minimum(np.array([c.speed for c in candidates]), p.max_speed)
    match = np.array([[_match_score(c, g, p) for g in gates] for c in candidates])
    match -= 1e-3 * np.arange(k)[None, :]  # tie-break: the earliest slots
    if span is None:  # no log: the video may start and end anywhere on the course (module docstring)
        return _align(match, times, along, turn, speeds, p, free_ends=True)[1]
    # the log's coverage of the race, most constrained first (module docstring)
    reach_from = along[None, :] <= p.max_speed * (times[:, None] - span[0])  # the log starts before the race
    reach_to = (along[-1] - along[None, :]) <= p.max_speed * (span[1] - times[:, None])  # it ends after it
    hypotheses = (reach_from & reach_to, reach_from, reach_to, np.ones_like(reach_from))
    aligned = [_align(np.where(h, match, -np.inf), times, along, turn, speeds, p) for h in hypotheses]
    # two alignments that differ only by the tie-break are equal: it sums to less than 1e-3 k per match
    tie = 1e-3 * k * m
    best = max(score for score, _ in aligned)
    return next(result for score, result in aligned if score >= best - tie)


def _align(match, times, along, turn, speeds, p: AssociationParams,
           free_ends: bool = False) -> tuple[float, list[int]]:
    """The best order-preserving alignment of candidates to slots: (its score, slot per candidate or -1).
    ``free_ends``: the slots before the first match and after the last cost nothing (a video of an unknown
    part of the race)."""
    m, k = match.shape
    end_skip = 0.0 if free_ends else p.cost_skip_slot
    nothing = -p.cost_drop_candidate * m - end_skip * k  # every candidate dropped, every slot skipped
    # best[i, j]: best score with candidate i matched to slot j, candidates before i all decided
    best = np.full((m, k), -np.inf)
    back = np.full((m, k, 2), -1, dtype=int)
    for i in range(m):
        # start: every earlier candidate dropped, every earlier slot skipped
        best[i] = match[i] - p.cost_drop_candidate * i - end_skip * np.arange(k)
        for i0 in range(i):
            dt = times[i] - times[i0]
            drop = p.cost_drop_candidate * (i - i0 - 1)
            for j in range(1, k):
                prev = best[i0, :j]
                straight = along[j] - along[:j]
                feasible = straight <= p.max_speed * dt
                cand = np.where(feasible, prev - p.cost_skip_slot * (j - 1 - np.arange(j)) - drop, -np.inf)
                v = np.nanmean([speeds[i], speeds[i0]]) if np.isfinite(speeds[[i, i0]]).any() else np.nan
                if np.isfinite(v):
                    ratio = v * dt / np.maximum(straight, 1.0)
                    z = np.maximum(ratio - p.leg_ratio, 0.0) / p.leg_ratio_sigma
                    leg = np.minimum(0.5 * z * z, p.leg_cost_cap)
                    # flown >= the course between the gates, on every leg (the speed's error in the sigma)
                    short = np.maximum(1.0 - ratio, 0.0) / p.leg_ratio_sigma
                    cand = cand - np.where(turn[j - 1] - np.r_[0, turn][: j] > 0, 0.0, leg)
                    cand = cand - np.minimum(0.5 * short * short, p.leg_cost_cap)
                j0 = int(np.argmax(cand))
                score = cand[j0] + match[i, j]
                if score > best[i, j]:
                    best[i, j] = score
                    back[i, j] = (i0, j0)
    # end: the remaining candidates dropped, the remaining slots skipped
    final = best - p.cost_drop_candidate * (m - 1 - np.arange(m))[:, None] - end_skip * (k - 1 - np.arange(k))
    result = [-1] * m
    if not np.isfinite(final.max()) or final.max() < nothing:
        return nothing, result
    i, j = np.unravel_index(int(np.argmax(final)), final.shape)
    score = float(final[i, j])
    while i >= 0:
        result[i] = int(j)
        i, j = back[i, j]
    return score, result
