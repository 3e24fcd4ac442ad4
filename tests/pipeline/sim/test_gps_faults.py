"""GPS faults injected into a telemetry table move exactly the fixes of their window, by their size."""

import numpy as np
import pandas as pd
import pytest

from pipeline.io.track import Origin
from pipeline.sim.gps_faults import GpsFault, inject_fault

ORIGIN = Origin(47.0, 8.0, 400.0)


def _table():
    t = np.round(np.arange(0.0, 30.0, 0.02), 6)
    ned = np.column_stack([10.0 * t, -3.0 * t, np.full(len(t), -20.0)])
    lla = ORIGIN.to_geodetic(ned)
    gps = np.isclose(np.mod(t, 0.2), 0.0) | np.isclose(np.mod(t, 0.2), 0.2)
    cols = {c: np.where(gps, lla[:, i], np.nan) for i, c in enumerate(("gps_lat", "gps_lon", "gps_alt"))}
    return pd.DataFrame({"time": t, **cols})


def _ne(df):
    ok = np.isfinite(df["gps_lat"])
    return df["time"][ok].to_numpy(), ORIGIN.to_ned(df["gps_lat"][ok], df["gps_lon"][ok], df["gps_alt"][ok])[:, :2]


def test_step_moves_only_the_fixes_in_its_window_by_its_size_and_direction():
    df = _table()
    out, win = inject_fault(df, ORIGIN, GpsFault("step", start=10.0, duration=5.0, magnitude=100.0,
                                                  direction=np.radians(90)))
    t, before = _ne(df)
    _, after = _ne(out)
    moved = np.linalg.norm(after - before, axis=1)
    inside = (t >= 10.0) & (t <= 15.0)
    assert win == (10.0, 15.0)
    np.testing.assert_allclose(moved[inside], 100.0, atol=0.05)
    np.testing.assert_allclose((after - before)[inside, 1], 100.0, atol=0.05)  # due east
    assert np.all(moved[~inside] < 1e-6)


def test_ramp_grows_linearly_then_holds_and_an_outlier_moves_one_fix():
    df = _table()
    out, _ = inject_fault(df, ORIGIN, GpsFault("ramp", start=10.0, duration=10.0, magnitude=141.0, ramp=3.0))
    t, before = _ne(df)
    moved = np.linalg.norm(_ne(out)[1] - before, axis=1)
    inside = (t >= 10.0) & (t <= 20.0)
    np.testing.assert_allclose(moved[inside], 141.0 * np.clip((t[inside] - 10.0) / 3.0, 0, 1), atol=0.05)
    out, win = inject_fault(df, ORIGIN, GpsFault("outlier", start=7.01, magnitude=2000.0))
    moved = np.linalg.norm(_ne(out)[1] - before, axis=1)
    assert np.sum(moved > 1.0) == 1 and moved.max() == pytest.approx(2000.0, abs=0.5)
    assert win[0] == win[1] == pytest.approx(7.2)


def test_gap_removes_and_freeze_repeats_the_fixes_of_the_window():
    df = _table()
    out, _ = inject_fault(df, ORIGIN, GpsFault("gap", start=10.0, duration=5.0))
    t, _ = _ne(out)
    assert not np.any((t >= 10.0) & (t <= 15.0)) and len(t) == len(_ne(df)[0]) - 26
    out, _ = inject_fault(df, ORIGIN, GpsFault("freeze", start=10.0, duration=5.0))
    t, ne = _ne(out)
    inside = (t >= 10.0) & (t <= 15.0)
    np.testing.assert_allclose(ne[inside], np.broadcast_to(ne[np.flatnonzero(inside)[0] - 1], ne[inside].shape))


def test_unknown_fault_kind_is_refused():
    with pytest.raises(ValueError, match="kind"):
        GpsFault("teleport", start=1.0)
