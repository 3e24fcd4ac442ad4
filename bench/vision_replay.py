"""Keep the per-frame observations of the guided vision stage on the evaluation clips, and score
tracks -> passages -> association -> fixes on them again without decoding (vision.stage.passages_of
depends on the frames only through their observations).

    python bench/vision_replay.py --keep /work/vclips --out DIR [--only NAME,...]   # per-frame path, timed
    python bench/vision_replay.py --clip demo/clip.mp4 --out DIR                    # one clip (sidecar race)
    python bench/vision_replay.py --replay DIR [--passages]                         # score again

``--keep`` runs ``run_vision_stage``'s inputs exactly (course, camera, attitude, GPS, the telemetry pass)
once per clip, pickles what ``passages_of`` needs and prints the clip's CPU seconds (telemetry pass, per
frame, the rest) and its score as ``bench_vision.score_clip`` counts it.  ``--replay`` recomputes the
passages with the current code.  ``--passages`` prints every passage's error.
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_vision import MATCH_S  # noqa: E402

import vision.stage as vstage  # noqa: E402
from vision.params import TimingParams  # noqa: E402


def score_fixes(fixes, true, passages: bool = False, name: str = "") -> dict:
    """``found``: gate and lap right (strict); ``by_gate``: the gate right whatever the lap (a short clip
    without telemetry has no lap information); ``wrong``: another gate; ``false``: no true passage near."""
    found, by_gate, wrong, false, errors = 0, 0, 0, 0, []
    for f in fixes:
        near = true[(true.time - f.time).abs() < MATCH_S]
        gate = near.gate_id == f.gate_id
        if near.empty:
            false += 1
            if passages:
                print(f"  {name} FALSE {f.gate_id} lap {f.lap} t {f.time:.3f}")
        elif gate.any():
            by_gate += 1
            found += int((near.lap[gate] == f.lap).any())
            errors.append(f.time - float(near.time.iloc[0]))
            if passages:
                print(f"  {name} {f.gate_id} lap {f.lap} (true lap {near.lap[gate].tolist()}) "
                      f"err {1e3 * errors[-1]:+7.2f} ms sigma {1e3 * f.sigma_time:.2f} ms")
        else:
            wrong += 1
            if passages:
                print(f"  {name} WRONG {f.gate_id} lap {f.lap} t {f.time:.3f} (true {near.gate_id.tolist()})")
    if passages:
        got = {f.gate_id for f in fixes}
        for t in true.itertuples():
            if t.gate_id not in got:
                print(f"  {name} MISSED {t.gate_id} lap {t.lap} t {t.time:.3f}")
    e = np.array(errors)
    return {"true": len(true), "found": found, "by_gate": by_gate, "false": false, "wrong": wrong,
            "rms_ms": float(1e3 * np.sqrt(np.mean(e**2))) if e.size else float("nan"),
            "max_ms": float(1e3 * np.abs(e).max()) if e.size else float("nan")}


def _true(race, meta):
    from pipeline.stages.vision import course_of_track
    from vision.passages import passage_horizon

    width = max(g.width for g in course_of_track(race.track).gates.values())
    reach = meta["end"] + passage_horizon(width, TimingParams())
    return race.passages[(race.passages.time >= meta["start"]) & (race.passages.time <= reach)]


def keep(folder: Path | None, out: Path, only: set[str] | None, clip: Path | None = None,
         mode: str = "guided") -> None:
    """``clip``: one video whose sidecar names its simulated race (the demo's render) instead of the
    evaluation clips of ``folder``.  ``mode``: ``guided`` (the telemetry), ``none`` (no telemetry, the default
    detector) or ``generic`` (no telemetry, ``VisionParams(generic=True)``)."""
    import json

    import vision_clips as vc

    from pipeline.io.camera_file import camera_for_video
    from pipeline.io.race_folder import load_race
    from pipeline.io.sidecar import video_offset_for
    from pipeline.io.telemetry import load_telemetry
    from pipeline.stages.vision import course_of_track, pose_prior, telemetry_inputs, video_span

    out.mkdir(parents=True, exist_ok=True)
    kept = {}
    real = vstage.passages_of

    def spy(*args):
        kept["args"] = args
        return real(*args)

    vstage.passages_of = spy
    print(f"{'clip':<30} {'found/true':>10} {'gate':>4} {'false':>5} {'wrong':>5} {'RMS ms':>7} {'max ms':>7} "
          f"{'pass CPU s':>10} {'frames CPU s':>12} {'frames':>6}  whole-frame regions")
    if clip is not None:
        jobs = [(clip.parent.name, clip, Path(json.loads(clip.with_suffix(".json").read_text())["race"]))]
    else:
        jobs = [(s.name, vc.clip_path(folder / "clips", s), folder / f"race_s{s.seed}") for s in vc.all_specs()
                if not only or s.name in only]
    for name, video, race in jobs:
        if not video.is_file():
            continue
        meta = json.loads(video.with_suffix(".json").read_text())
        r = load_race(race)
        tel = load_telemetry(r.telemetry_path, r.track)
        offset = video_offset_for(video, None)
        camera = camera_for_video(video, None)
        if mode == "guided":
            attitude, gps = telemetry_inputs(tel)
            pose_prior(tel, until=meta["end"])  # compiles once (cached)
        c0 = time.process_time()
        if mode == "guided":
            pose, _ = pose_prior(tel, until=video_span(video)[1] - offset)
        else:
            attitude, gps, pose = None, None, None
        c1 = time.process_time()
        res = vstage.run_vision(video, course_of_track(r.track), camera, offset, attitude=attitude, gps=gps,
                                pose=pose, keep_detections=True,
                                params=vstage.VisionParams(generic=mode == "generic"))
        c2 = time.process_time()
        w, h = meta["width"], meta["height"]
        whole = np.mean([np.any((fg.prediction.box[:, 2] - fg.prediction.box[:, 0] >= w - 1)
                                & (fg.prediction.box[:, 3] - fg.prediction.box[:, 1] >= h - 1))
                         for fg in res.guides.values()]) if res.guides else float("nan")
        with open(out / f"{name}.pkl", "wb") as fh:
            pickle.dump({"args": kept["args"], "true": _true(r, meta)}, fh)
        s = score_fixes(res.fixes, _true(r, meta))
        print(f"{name:<30} {s['found']:>4}/{s['true']:<5} {s['by_gate']:>4} {s['false']:>5} {s['wrong']:>5} "
              f"{s['rms_ms']:7.2f} {s['max_ms']:7.2f} {c1 - c0:10.2f} {c2 - c1:12.2f} {meta['frames']:6d}  "
              f"{100 * whole:.0f} %", flush=True)


def replay(folder: Path, passages: bool) -> None:
    tot = [0, 0, 0, 0, 0]
    for path in sorted(folder.glob("*.pkl")):
        with open(path, "rb") as fh:
            d = pickle.load(fh)
        _, fixes, _, _ = vstage.passages_of(*d["args"])
        s = score_fixes(fixes, d["true"], passages, path.stem)
        tot = [a + s[k] for a, k in zip(tot, ("found", "true", "by_gate", "false", "wrong"), strict=True)]
        print(f"{path.stem:<30} {s['found']:>4}/{s['true']:<5} {s['by_gate']:>4} {s['false']:>5} {s['wrong']:>5} "
              f"{s['rms_ms']:7.2f} {s['max_ms']:7.2f}", flush=True)
    print(f"{'clip':<30} {'strict':>10} {'gate':>4} {'false':>5} {'wrong':>5}")
    print(f"{'all':<30} {tot[0]:>4}/{tot[1]:<5} {tot[2]:>4} {tot[3]:>5} {tot[4]:>5}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, help="evaluation clip folder (bench_vision.py --make)")
    ap.add_argument("--out", type=Path, help="--keep: where the observations go")
    ap.add_argument("--only", help="--keep: comma-separated clip names")
    ap.add_argument("--clip", type=Path, help="keep this one video instead (its sidecar names its race)")
    ap.add_argument("--mode", default="guided", choices=("guided", "none", "generic"),
                    help="--keep: guided (telemetry), none (no telemetry) or generic (no telemetry, generic detector)")
    ap.add_argument("--replay", type=Path, help="folder of kept observations")
    ap.add_argument("--passages", action="store_true", help="--replay: every passage's error and the misses")
    args = ap.parse_args()
    if args.keep or args.clip:
        keep(args.keep, args.out, set(args.only.split(",")) if args.only else None, args.clip, args.mode)
    elif args.replay:
        replay(args.replay, args.passages)
    else:
        ap.error("--keep or --replay")


if __name__ == "__main__":
    main()
