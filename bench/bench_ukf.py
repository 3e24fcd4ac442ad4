"""Median time of one UKF step on the 16-state model: ours next to filterpy's UnscentedKalmanFilter.

    python bench/bench_ukf.py [--repeats 300]

A step = forecast over one 50 Hz input interval + the assimilation of an AHRS/TAS/baro
vector (m = 6), and the same with a GPS fix as well (m = 8).  Same model
(estimation.model.rk4_step), same data (a synthetic flight), same sigma points (filterpy's
JulierSigmaPoints(kappa=0) = our cubature rule plus a zero-weight centre).  filterpy has only
additive noise, so the comparison uses the additive form (Q1 = None); our augmented-Q1 step
(the filters' default) is listed too.  Figures depend on machine load.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from est_flight import filter_setup, make_flight  # noqa: E402
from filterpy.kalman import JulierSigmaPoints, UnscentedKalmanFilter  # noqa: E402

from estimation import model, ukf  # noqa: E402


def _median_us(fn, repeats):
    fn()  # warm-up (and JIT compilation where there is one)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def _bench_case(present, k, j_gps, x0, P0, Q1, Q2, u0, u1, repeats):
    """(ours additive, ours augmented Q1, filterpy) median step times [us] for the sensors present."""
    y = np.concatenate([s.values[j_gps if s.name == "gps" else k] for s in present])
    R = np.zeros((y.size, y.size))
    o = 0
    for s in present:
        R[o : o + s.dim, o : o + s.dim] = s.R[j_gps if s.name == "gps" else k]
        o += s.dim
    hs = [s.h for s in present]
    quat = [slice(0, 4)]

    def ours(q1):
        def step():
            x, P = ukf.forecast(x0, P0, u0, u1, 0.02, q1, Q2)  # eq. (10)
            y_hat, P_yy, P_xy = ukf.predict_measurements(x, P, hs)
            yy = ukf.align_quaternion_sign(y, y_hat, quat)
            return ukf.data_assimilation(x, P, yy, y_hat, P_yy + R, P_xy)  # eq. (11)

        return step

    fp = UnscentedKalmanFilter(16, y.size, 0.02, hx=None, fx=None, points=JulierSigmaPoints(16, kappa=0.0))
    fp.Q = Q2

    def hx(x):
        return np.concatenate([h(x) for h in hs])

    def fx(s, dt, a, b):
        return model.rk4_step(s, a, b, dt)

    def filterpy_step():
        fp.x, fp.P = x0.copy(), P0.copy()
        fp.predict(dt=0.02, fx=fx, a=u0, b=u1)
        fp.update(y, R=R, hx=hx)

    return (
        _median_us(ours(None), repeats),
        _median_us(ours(Q1), repeats),
        _median_us(filterpy_step, max(20, repeats // 10)),
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=300)
    args = ap.parse_args(argv)
    f = make_flight(4.0)
    x0, P0, Q1, Q2 = filter_setup(f)
    streams = {s.name: s for s in f.streams()}
    k = 100
    base = [streams["ahrs"], streams["tas"], streams["baro"]]
    cases = {"AHRS+TAS+baro": base, "AHRS+TAS+baro+GPS": base + [streams["gps"]]}
    rows = [
        (label, *_bench_case(present, k, 5, x0, P0, Q1, Q2, f.u[k], f.u[k + 1], args.repeats))
        for label, present in cases.items()
    ]
    print(f"median of one UKF step, 16-state model (load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores)")
    print(f"{'update':<20} {'ours additive [us]':>19} {'ours +Q1 aug [us]':>18} {'filterpy [us]':>14} {'ratio':>7}")
    for label, a, b, c in rows:
        print(f"{label:<20} {a:>19.1f} {b:>18.1f} {c:>14.1f} {c / a:>6.1f}x")
    print("goal: <= 20 us per step")


if __name__ == "__main__":
    main()
