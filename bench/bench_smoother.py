"""Smoother cost per grid step relative to its forward filter, for every variant.

    python bench/bench_smoother.py [--duration 10] [--repeat 3]

Times (best of ``repeat``) on the model-consistent synthetic flight of the tests (IMU
50 Hz; AHRS, TAS, baro 10 Hz; GPS 5 Hz; camera fixes 1 Hz):

* ``filter``: :func:`estimation.run.run_filter` (the forward filter alone);
* ``two-filter`` / ``urts``: :func:`estimation.smoother.smooth` given that forward result,
  i.e. the extra cost of smoothing (backward filter + eq. 17-18 fusion / RTS pass);
* ``fusion``: eq. (17)-(18) alone, vectorised over all grid points;
* ``smooth()``: the whole two-filter smoother including its own forward pass.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from estimation import model, run, smoother  # noqa: E402
from estimation.two_filter import two_filter_combine  # noqa: E402
from tests.support.smoother_flight import make_flights  # noqa: E402


def _best(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="s of flight (default 10)")
    ap.add_argument("--repeat", type=int, default=3, help="best of N runs (default 3)")
    a = ap.parse_args(argv)
    f = make_flights([1], a.duration, camera_times=np.arange(1.0, a.duration, 1.0), camera_sigma=0.3)[0]
    streams = f.streams()
    args = (f.t, f.u, streams, f.x0, f.P0, f.Q1, f.Q2)
    rows = []
    for variant in run.VARIANTS:
        t_f, fwd = _best(lambda v=variant: run.run_filter(*args, variant=v), a.repeat)
        K = fwd.time.size
        t_tf, _ = _best(lambda v=variant, fw=fwd: smoother.smooth(v, *args, forward=fw), a.repeat)
        t_ur, _ = _best(lambda v=variant, fw=fwd: smoother.smooth(v, *args, forward=fw, method="urts"), a.repeat)
        t_fu, _ = _best(lambda fw=fwd: two_filter_combine(fw.x, fw.P, fw.x, fw.P, quat=model.QUAT), a.repeat)
        t_all, _ = _best(lambda v=variant: smoother.smooth(v, *args), a.repeat)
        rows.append((variant, K, t_f / K, t_tf / K, t_ur / K, t_fu / K, t_all / K))
    print(f"synthetic flight {a.duration:g} s, best of {a.repeat}; ms per grid step (ratio to the forward filter)")
    print("| variant | grid steps | filter | two-filter extra | URTS extra | fusion eq. 17-18 | smooth() total |")
    print("|---|---|---|---|---|---|---|")
    for v, K, tf, ttf, tur, tfu, tall in rows:
        print(f"| {v} | {K} | {1e3 * tf:.3f} | {1e3 * ttf:.3f} ({ttf / tf:.2f}x) | {1e3 * tur:.3f} ({tur / tf:.2f}x) "
              f"| {1e3 * tfu:.3f} ({tfu / tf:.2f}x) | {1e3 * tall:.3f} ({tall / tf:.2f}x) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
