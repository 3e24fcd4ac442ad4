"""SIGINT / SIGTERM at random points of a short ``racepath run``: the folder holds the previous complete
result set or the new complete one, never a mix, and no worker process outlives the run.

A few points here (CI time); ``python bench/bench_signals.py --points 40`` tries many more.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.stages.interrupt import Interrupted, interruptible
from tests.support import interrupts
from tests.support.vision_race import race  # noqa: F401  (session fixture)

POINTS = 2  # random interruption points per CI run (bench/bench_signals.py: more)


@pytest.fixture(scope="module")
def runs(tmp_path_factory, race):  # noqa: F811
    """Run A into a folder, then B into a copy of it (the complete new set and its duration)."""
    root = tmp_path_factory.mktemp("signals")
    tel = interrupts.crop_telemetry(race, root / "telemetry.csv")
    video = interrupts.tiny_clip(root / "clip.mp4")
    previous = root / "previous"
    assert main(interrupts.run_argv(tel, video, previous, interrupts.VARIANTS_A)[3:]) == 0
    complete = root / "complete"
    t0 = time.perf_counter()
    res = interrupts.interrupt_run(tel, video, previous, complete, set(), delay=1e9, signum=signal.SIGTERM)
    assert res.returncode == 0
    names = set(interrupts.snapshot(complete))
    assert "estimates/smoother1.parquet" not in names, "a re-run left the previous set's stale file"
    assert "estimates/filter3.parquet" in names and "manifest.txt" in names
    print(f"run B: {time.perf_counter() - t0:.1f} s")
    return root, (tel, video), previous, names, time.perf_counter() - t0


def test_a_rerun_replaces_the_whole_previous_result_set(runs):
    """Before: a second run kept the first run's files it did not write (issue 16 item 4)."""
    root, _, previous, names, _ = runs
    listed = set((root / "complete" / "manifest.txt").read_text().split())
    assert listed | {"manifest.txt"} == names
    assert "estimates/smoother1.parquet" in interrupts.snapshot(previous)


def test_signals_at_random_points_leave_the_previous_or_the_new_set_and_no_process(runs):
    root, tel, previous, names, duration = runs
    rng = np.random.default_rng(16)
    outcomes = []
    for k in range(POINTS):
        delay = float(rng.uniform(0.0, duration))
        signum = (signal.SIGTERM, signal.SIGINT)[k % 2]
        res = interrupts.interrupt_run(*tel, previous, root / f"try{k}", names, delay, signum)
        outcomes.append(res)
        assert res.state in ("previous", "new"), (delay, signum, res)
        assert not res.leftover_processes, (delay, signum, res)
    print("interruptions:", [(round(o.delay, 1), o.state, o.returncode) for o in outcomes])


def _sleep(seconds):
    time.sleep(seconds)
    return seconds


def test_sigterm_kills_the_pool_workers_and_unwinds():
    """Before: SIGTERM during the filter runs left two orphaned workers alive (issue 16 item 3)."""
    from concurrent.futures import ProcessPoolExecutor

    threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGTERM)).start()
    t0 = time.perf_counter()
    with pytest.raises(Interrupted), interruptible(), ProcessPoolExecutor(max_workers=2) as pool:
        futures = [pool.submit(_sleep, 30.0) for _ in range(2)]
        for f in futures:
            f.result()
    assert time.perf_counter() - t0 < 10.0
    assert multiprocessing.active_children() == []
