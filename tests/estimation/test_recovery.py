"""Recovery without camera fixes: a drag-off ramp is flagged while it happens and the filter is back
on the good GPS within 5 s of its end (issue 13's bar), with the robust profile's physical Q2
(``pipeline.stages.estimate.robust_Q2``).  With the paper's Q2 the estimate follows the ramp
(a 7 m/s/sqrt(s) velocity and 5 m/sqrt(s) position random walk absorb 33 m/s), nothing flags it,
and the filter is locked out after it (> 100 m off 5 s later): these tests fail there."""

from __future__ import annotations

import numpy as np
import pytest

from estimation import model
from estimation.filters import run_filter
from estimation.smoother import smooth
from tests.support import fault_flight as ff
from tests.support import offset_flight as of

RAMP = {"kind": "ramp", "start": 6.0, "end": 14.0, "magnitude": 100.0, "ramp": 3.0}
DURATION = 21.0


@pytest.fixture(scope="module")
def ramp_runs():
    out = {}
    for paper in (False, True):
        f, (x0, P0, Q1, Q2) = of.flight(DURATION, paper_q2=paper)
        streams = of.streams(f, RAMP)
        out[paper] = f, run_filter(f.t_u, f.u, streams, x0, P0, Q1, Q2, variant="imm", config=of.config(Q2))
    return out


def test_after_a_drag_off_ramp_the_filter_is_back_under_3m_within_5s_without_camera_fixes(ramp_runs):
    f, res = ramp_runs[False]
    err, inside = of.errors(f, res.time, res.x, res.P[:, model.POS, model.POS])
    after = res.time >= RAMP["end"] + 5.0
    assert err[after].max() < 3.0, f"{err[after].max():.1f} m 5 s after the ramp"
    ramp = (res.time >= RAMP["start"]) & (res.time <= RAMP["end"])
    assert err[ramp].max() < 30.0  # dead reckoning once caught, not the 100 m of the spoof
    # its ellipses hold the truth over the flight; inside the ramp 0.975 measured (0.92 before the rollback,
    # estimation/gps_rollback.py): the ~4 m the filter follows before the alarm are outside the ellipse then
    assert inside[~ramp].mean() >= 0.97 and inside[ramp].mean() >= 0.9
    f_old, old = ramp_runs[True]
    err_old, _ = of.errors(f_old, old.time, old.x, old.P[:, model.POS, model.POS])
    assert err_old[after].min() > 50.0  # the paper's Q2: followed, then locked out


def test_a_drag_off_ramp_is_flagged_while_it_happens(ramp_runs):
    f, res = ramp_runs[False]
    caught, false = ff.flagged_fraction(f, res, RAMP["start"], RAMP["end"])
    n_bad = int(((f.t_gps >= RAMP["start"]) & (f.t_gps <= RAMP["end"])).sum())
    hit = caught * n_bad
    f1 = 2.0 * hit / (hit + false + n_bad)
    # measured 0.925 / 0 / 0.961 (before re-acquisition counted at the window's statistic: 4 false, 0.914;
    # tests/estimation/test_gps_rollback.py holds the 0.95); the paper's Q2 flags nothing
    assert caught >= 0.85 and false <= 4 and f1 >= 0.9, (caught, false, f1)
    f_old, old = ramp_runs[True]
    assert ff.flagged_fraction(f_old, old, RAMP["start"], RAMP["end"])[0] < 0.2  # the paper's Q2: never flagged


def test_the_smoother_is_back_under_3m_within_5s_of_a_ramp_too():
    f, (x0, P0, Q1, Q2) = of.flight(DURATION)
    res = smooth("imm", f.t_u, f.u, of.streams(f, RAMP), x0, P0, Q1, Q2, config=of.config(Q2))
    err, inside = of.errors(f, res.time, res.x, res.P[:, model.POS, model.POS])
    after = res.time >= RAMP["end"] + 5.0
    assert err[after].max() < 3.0 and inside.mean() >= 0.97


def test_the_kinematic_process_noise_is_the_specs_physics_at_any_step():
    from pipeline.io.sensor_specs import SensorSpecs
    from pipeline.stages.estimate import Q2_FLOOR, robust_Q2, velocity_error

    specs = SensorSpecs()
    Q2 = robust_Q2(specs)
    # the scale error's Gauss-Markov velocity error (2 s V, tau = T), the same on the three NED axes, is carried
    # by the velocity-error states (no Q2: their exact step adds their noise); u, v, w and x_E, y_E, z_E only
    # the floor
    assert specs.velocity_error(80.0) == pytest.approx((2.0 * 0.005 * 80.0, 3.0))
    assert velocity_error(specs, 40.0) == pytest.approx((0.4, 3.0))  # sigma_v goes as V
    assert velocity_error(specs, 0.0) is None and velocity_error(SensorSpecs(accel_scale_error=0.0), 80.0) is None
    assert Q2.shape == (21, 21) and not Q2[model.VERR].any() and robust_Q2(specs, False).shape == (18, 18)
    np.testing.assert_allclose(np.diag(Q2)[7:10], Q2_FLOOR**2)
    np.testing.assert_allclose(np.diag(Q2)[0:3], Q2_FLOOR**2)
    # the quaternion: a quarter of the gyro scale error's attitude walk 2 (s pi)^2 / T per component
    np.testing.assert_allclose(np.diag(Q2)[3:7], 2.0 * (0.005 * np.pi) ** 2 / 3.0 / 4.0 * 0.02)
