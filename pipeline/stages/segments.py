"""A log with logger dropouts estimated as flights between the dropouts (docs/telemetry.md, "Gaps").

The filters dead-reckon across an IMU gap of at most ``estimate.IMU_GAP_MAX`` (1 s, derived
there), Smoother 4 across none (:func:`graph_gap`); across a longer one nothing is known of the
motion, so the log is cut at each such gap
and every piece is estimated on its own (its own initial state from the first samples after the
gap), then the pieces' estimates are joined per variant.  The joined estimate has no sample
inside a gap (exports and plots draw a straight line across it).  A piece too short for an
initial state (< ``MIN_SEGMENT``) is left out with a note.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.errors import RacepathError
from pipeline.stages import estimate as estimate_stage
from pipeline.stages.progress import stage
from pipeline.stages.results import Estimate, Innovations, Signal

MIN_SEGMENT = estimate_stage.INIT_WINDOW  # s: the window the initial position and velocity are fitted over


def segments(tel, gap_max: float = estimate_stage.IMU_GAP_MAX) -> list[tuple[float, float]]:
    """(start, end) [s] of the pieces of the log between IMU gaps longer than ``gap_max``."""
    t = tel.imu.time
    k = np.flatnonzero(np.diff(t) > gap_max)
    starts, ends = np.r_[t[0], t[k + 1]], np.r_[t[k], t[-1]]
    return [(float(a), float(b)) for a, b in zip(starts, ends, strict=True)]


def _cat(values):
    return np.concatenate([np.asarray(v) for v in values], axis=0)


def join(parts: list[Estimate]) -> Estimate:
    """One variant's estimates of consecutive pieces as one Estimate (arrays joined, counts summed)."""
    first = parts[0]
    innovations = {}
    for name in {n for p in parts for n in p.innovations}:
        recs = [p.innovations[name] for p in parts if name in p.innovations]
        acc = None if any(r.accepted is None for r in recs) else _cat([r.accepted for r in recs])
        innovations[name] = Innovations(_cat([r.time for r in recs]), _cat([r.nu for r in recs]),
                                        _cat([r.S for r in recs]), acc)
    s_k = [p.s_k for p in parts if p.s_k is not None]
    rejected = {}
    for p in parts:
        for k, n in p.rejected.items():
            rejected[k] = rejected.get(k, 0) + n
    back = None
    if all(p.rejected_backward is not None for p in parts):
        back = {}
        for p in parts:
            for k, n in p.rejected_backward.items():
                back[k] = back.get(k, 0) + n
    rej_t = {k: _cat([p.rejected_time[k] for p in parts if k in p.rejected_time])
             for k in {k for p in parts for k in p.rejected_time}}
    unfused = [p.fusion_unfused for p in parts]
    return dataclasses.replace(
        first, time=_cat([p.time for p in parts]), x=_cat([p.x for p in parts]), P_pos=_cat([p.P_pos for p in parts]),
        innovations=innovations,
        s_k=Signal(_cat([s.time for s in s_k]), _cat([s.values for s in s_k])) if s_k else None,
        model_prob=None if first.model_prob is None else _cat([p.model_prob for p in parts]),
        runtime_s=float(sum(p.runtime_s for p in parts)), rejected=rejected, rejected_backward=back,
        rejected_time=rej_t, fusion_unfused=None if None in unfused else int(sum(unfused)),
        P_wind=None if first.P_wind is None else _cat([p.P_wind for p in parts]))


def graph_gap(tel) -> float:
    """The longest IMU step Smoother 4 integrates: GAP_FACTOR (3) median steps, i.e. no dropout at all.

    Its IMU factors carry only the IMU's noise density (no process noise like the filters' Q2): across a
    gap T its preintegration sigma is ~ density T^1.5 (mm at 0.5 s) against the 0.5 a T^2 (metres) a
    maneuver puts off the interpolated input, so every dropout is a cut for it.  Measured (1-lap race,
    dropouts of 0.5, 2 and 5 s): the piece with the 0.5 s dropout 18.9 m RMSE uncut.
    """
    from pipeline.io.telemetry import GAP_FACTOR

    return GAP_FACTOR * float(np.median(np.diff(tel.imu.time)))


def check_duration(tel) -> None:
    """Refuse a log whose IMU spans less than MIN_SEGMENT: no piece of it can be estimated (the initial
    position and velocity are fitted over its first MIN_SEGMENT s), said before any vision or estimation."""
    span = float(tel.imu.time[-1] - tel.imu.time[0])
    if span < MIN_SEGMENT:
        raise RacepathError(
            f"{tel.source}: the IMU spans {span:.2f} s ({tel.imu.time[0]:.2f} to {tel.imu.time[-1]:.2f} s); the "
            f"estimation needs at least {MIN_SEGMENT:g} s (its initial position and velocity are fitted over the "
            f"first {MIN_SEGMENT:g} s)")


def _pieces(tel, gap: float) -> list[tuple[float, float]]:
    pieces = segments(tel, gap)
    for a, b in pieces:
        if b - a < MIN_SEGMENT:
            stage(f"the log's piece {a:.2f}-{b:.2f} s between IMU gaps is shorter than {MIN_SEGMENT:g} s: left out")
    if len(pieces) > 1:
        gaps = ", ".join(f"{b0:.2f}-{a1:.2f} s" for (_, b0), (a1, _) in zip(pieces[:-1], pieces[1:], strict=True))
        stage(f"IMU gaps longer than {gap:.3g} s at {gaps}: {len(pieces)} pieces estimated apart")
    return [(a, b) for a, b in pieces if b - a >= MIN_SEGMENT]


def estimate_pieces(tel, fixes, specs, profile: str, variants, jobs: int = 1, progress=None,
                    bearings=None, bearings_white: bool = True) -> dict[str, Estimate]:
    """run_variants over each piece of the log between IMU gaps, joined per variant: the filters' pieces are
    cut at gaps > IMU_GAP_MAX, Smoother 4's at any dropout (:func:`graph_gap`); camera fixes and pylon bearings
    (pipeline.io.bearings) go to the piece they fall in."""
    from pipeline.stages.graph_variant import GRAPH

    groups = {}
    for v in variants:
        groups.setdefault(graph_gap(tel) if v.filter == GRAPH else estimate_stage.IMU_GAP_MAX, []).append(v)
    out = {}
    for gap, group in groups.items():
        kept = _pieces(tel, gap)
        results = []
        for a, b in kept:
            part = tel if len(kept) == 1 and len(segments(tel, gap)) == 1 else tel.between(a, b)
            fx = None if fixes is None or not len(fixes) else fixes[(fixes["time"] >= a) & (fixes["time"] <= b)]
            br = None if bearings is None or not len(bearings) else bearings[(bearings["time"] >= a)
                                                                           & (bearings["time"] <= b)]
            problem = estimate_stage.build_problem(part, fx, specs, profile, bearings=br,
                                                   bearings_white=bearings_white)
            # a piece without camera fixes runs its variants without them (the whole log without any: run_variants
            # refuses the "+ G" variants as before)
            wanted = group if fx is None else [v for v in group if not v.camera or len(fx) > 0]
            if bearings is not None and len(bearings):  # the same for the "+ B" variants
                wanted = [v for v in wanted if not v.bearings or (br is not None and len(br) > 0)]
            if wanted:
                results.append(estimate_stage.run_variants(problem, wanted, jobs=jobs, progress=progress))
        for v in group:
            parts = [r[v.key] for r in results if v.key in r]
            if not parts:
                stage(f"{v.label}: no piece of the log between IMU gaps to estimate it on: left out")
                continue
            if len(parts) < len(kept):
                stage(f"{v.label}: estimated on {len(parts)} of {len(kept)} pieces of the log")
            out[v.key] = join(parts) if len(parts) > 1 else parts[0]
    if not out:
        raise RacepathError(f"{tel.source}: no variant could be estimated (see the messages above)")
    return {v.key: out[v.key] for v in variants if v.key in out}
