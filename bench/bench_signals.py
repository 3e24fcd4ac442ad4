"""SIGINT / SIGTERM at many random points of a short ``racepath run`` (the CI test tries a few).

For each point: a copy of a folder holding run A, run B started in it (other variants, so another set
of files), a signal after a random delay in [0, duration of a complete B run]; the folder must then hold
A's set byte for byte or B's set complete, and no process of the run may be left.

    python bench/bench_signals.py [--points 40] [--seed 16]
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one

from pipeline.cli import main as cli_main  # noqa: E402
from tests.support import interrupts  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=40)
    parser.add_argument("--seed", type=int, default=16)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench-signals-"))
    assert cli_main(["simulate", "--out", str(root / "race"), "--seed", "1"]) == 0
    tel = interrupts.crop_telemetry(root / "race", root / "telemetry.csv")
    video = interrupts.tiny_clip(root / "clip.mp4")
    previous = root / "previous"
    assert cli_main(interrupts.run_argv(tel, video, previous, interrupts.VARIANTS_A)[3:]) == 0
    full = interrupts.interrupt_run(tel, video, previous, root / "complete", set(), 1e9, signal.SIGTERM)
    assert full.returncode == 0
    names = set(interrupts.snapshot(root / "complete"))
    print(f"complete run B: {full.seconds:.1f} s, {len(names)} files")
    rng = np.random.default_rng(args.seed)
    tally, bad = Counter(), []
    t0 = time.perf_counter()
    for k in range(args.points):
        delay = float(rng.uniform(0.0, full.seconds))
        signum = (signal.SIGTERM, signal.SIGINT)[k % 2]
        res = interrupts.interrupt_run(tel, video, previous, root / "try", names, delay, signum)
        tally[(signal.Signals(signum).name, res.state if res.state in ("previous", "new") else "MIXED")] += 1
        if res.state not in ("previous", "new") or res.leftover_processes:
            bad.append(res)
        print(f"{k + 1:3d}  {signal.Signals(signum).name:7s} at {delay:5.1f} s -> {res.state:8s} "
              f"exit {res.returncode:4d}  processes left: {res.leftover_processes}", flush=True)
    print(f"\n{args.points} points in {time.perf_counter() - t0:.0f} s")
    for (sig, state), n in sorted(tally.items()):
        print(f"  {sig:7s} {state:8s} {n}")
    print(f"mixed folders or processes left: {len(bad)}")
    shutil.rmtree(root, ignore_errors=True)
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
