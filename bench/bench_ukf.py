"""Median time of one UKF step on the 16-state model: ours next to filterpy's UnscentedKalmanFilter.

    python bench/bench_ukf.py [--repeats 300]

A step = forecast over one 50 Hz input interval + the assimilation of an AHRS/TAS/baro
vector (m = 6), and the same with a GPS fix as well (m = 8), through the same step interface
the run loop uses (estimation.steps: numpy, and the compiled kernels of estimation.fastukf).  Same model
(estimation.model.rk4_step), same data (a synthetic flight), same sigma points (filterpy's
JulierSigmaPoints(kappa=0) = our cubature rule plus a zero-weight centre).  filterpy has only
additive noise, so the comparison uses the additive form (Q1 = None); our augmented-Q1 step
(the filters' default) is listed too.  filterpy's column is NaN when it is not installed (it is no
dependency).  Figures depend on machine load.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

try:  # filterpy is not a dependency: its column is left out when it is not installed
    from filterpy.kalman import JulierSigmaPoints, UnscentedKalmanFilter
except ImportError:
    UnscentedKalmanFilter = None

from estimation import model  # noqa: E402
from estimation.measurements import stack_measurements  # noqa: E402
from estimation.steps import make_steps  # noqa: E402
from tests.support.est_flight import filter_setup, make_flight  # noqa: E402


def _median_us(fn, repeats):
    """Median wall time of one call [us] (after a warm-up call: JIT compilation, caches)."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def _cpu_us(fn, repeats):
    """Process CPU time per call [us] over ``repeats`` calls: less sensitive to other processes' load."""
    fn()
    t0 = time.process_time()
    for _ in range(repeats):
        fn()
    return 1e6 * (time.process_time() - t0) / repeats


def _bench_case(present, k, j_gps, x0, P0, Q1, Q2, u0, u1, repeats):
    """Median step times [us]: ours (numpy, numba) x (additive, augmented Q1), and filterpy."""
    items = [(i, j_gps if s.name == "gps" else k) for i, s in enumerate(present)]
    vec = stack_measurements(present, items)
    out = {}
    for backend in ("numpy", "numba"):
        for label, q1 in (("additive", None), ("+Q1", Q1)):
            steps = make_steps(backend, q1, Q2)

            def step(steps=steps):
                x, P = steps.forecast(x0, P0, u0, u1, 0.02)  # eq. (10)
                return steps.update(x, P, vec, vec.R)  # eq. (10)-(11)

            out[f"{backend} {label}"] = _median_us(step, repeats)
            if backend == "numba":
                out[f"numba {label} cpu"] = _cpu_us(step, 10 * repeats)

    if UnscentedKalmanFilter is None:
        out["filterpy additive"] = float("nan")
        return out
    fp = UnscentedKalmanFilter(16, vec.y.size, 0.02, hx=None, fx=None, points=JulierSigmaPoints(16, kappa=0.0))
    fp.Q = Q2

    def hx(x):
        return np.concatenate([h(x) for h in vec.hs])

    def fx(s, dt, a, b):
        return model.rk4_step(s, a, b, dt)

    def filterpy_step():
        fp.x, fp.P = x0.copy(), P0.copy()
        fp.predict(dt=0.02, fx=fx, a=u0, b=u1)
        fp.update(vec.y, R=vec.R, hx=hx)

    out["filterpy additive"] = _median_us(filterpy_step, max(20, repeats // 10))
    return out


def _pass_cpu_us(f, streams, x0, P0, Q1, Q2, repeats: int = 3):
    """CPU time per grid row [us] of whole compiled passes (estimation.filter_pass: the time loop in numba) over
    the flight, every row carrying the AHRS/TAS/baro vector: the step as the filters run it, no Python per row."""
    from estimation.filters import FilterConfig, run_filter

    cfg = FilterConfig(backend="numba", Q2=Q2)
    run = lambda: run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, config=cfg)  # noqa: E731
    K = run().time.shape[0]  # warm-up: kernels loaded
    t0 = time.process_time()
    for _ in range(repeats):
        run()
    return 1e6 * (time.process_time() - t0) / repeats / K


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=500)
    args = ap.parse_args(argv)
    f = make_flight(4.0)
    x0, P0, Q1, Q2 = filter_setup(f)
    streams = {s.name: s for s in f.streams()}
    k = 100
    base = [streams["ahrs"], streams["tas"], streams["baro"]]
    cases = {"AHRS+TAS+baro": base, "AHRS+TAS+baro+GPS": base + [streams["gps"]]}
    results = {
        label: _bench_case(p, k, 5, x0, P0, Q1, Q2, f.u[k], f.u[k + 1], args.repeats) for label, p in cases.items()
    }
    cols = list(next(iter(results.values())))
    load = os.getloadavg()[0]
    print(f"median time of one UKF step [us], 16-state model, load average {load:.2f} on {os.cpu_count()} cores")
    print(f"{'update':<18}" + "".join(f"{c:>20}" for c in cols) + f"{'fp/numpy':>10}{'fp/numba':>10}")
    for label, r in results.items():
        fp = r["filterpy additive"]
        print(
            f"{label:<18}"
            + "".join(f"{r[c]:>20.1f}" for c in cols)
            + f"{fp / r['numpy additive']:>9.1f}x{fp / r['numba additive']:>9.1f}x"
        )
    print("median wall time per step; 'cpu' = process CPU time per step (robust to the load of other processes)")
    print("ratios on the same (additive-noise) model; '+Q1' = input noise by state augmentation (44 points)")
    long = make_flight(60.0)
    slow = [s for s in long.streams() if s.name in ("ahrs", "tas", "baro")]
    lx0, lP0, lQ1, lQ2 = filter_setup(long)
    print(f"\ncompiled pass (run_filter over a 60 s flight, AHRS/TAS/baro at every 50 Hz row), CPU per row: "
          f"additive {_pass_cpu_us(long, slow, lx0, lP0, None, lQ2):.1f} us, "
          f"+Q1 {_pass_cpu_us(long, slow, lx0, lP0, lQ1, lQ2):.1f} us")
    print("goal: <= 10 us per step")


if __name__ == "__main__":
    main()
