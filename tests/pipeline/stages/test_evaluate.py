"""Evaluation: the accuracy index ê, errors vs truth, ellipse coverage and GPS-flag scores."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from estimation.model import N_STATE
from pipeline.stages import evaluate as ev
from pipeline.stages.results import VARIANT_BY_KEY, VARIANTS, Estimate
from tests.support import synthetic


def _estimate(key, t, ned, offset=(0.0, 0.0, 0.0), P=None, prob=None):
    x = np.zeros((len(t), N_STATE))
    x[:, 3] = 1.0
    x[:, 7:10] = ned + np.asarray(offset)
    P = np.tile(np.eye(3), (len(t), 1, 1)) if P is None else P
    return Estimate(VARIANT_BY_KEY[key], t, x, P, model_prob=prob)


@pytest.fixture(scope="module")
def race():
    trk = synthetic.track()
    t, ned, passages = synthetic.truth_path(trk)
    frame = pd.DataFrame({"lap": passages.lap, "gate_id": passages.gate_id, "time": passages.time,
                          "north": passages.ned[:, 0], "east": passages.ned[:, 1]})
    return trk, t, ned, frame


def test_accuracy_index_is_horizontal_distance_to_gate_centre_at_passage(race):
    trk, t, ned, passages = race
    # the synthetic path crosses each gate centre (20 m up) at the passage time; an offset of
    # (3, 4, -7) m shows as ê = 5 m: horizontal distance only
    ests = {"filter1": _estimate("filter1", t, ned, (3.0, 4.0, -7.0)), "filter1_g": _estimate("filter1_g", t, ned)}
    acc = ev.accuracy_index(ests, trk, passages)
    np.testing.assert_allclose(acc.loc[acc.variant == "filter1", "e_hat"], 5.0, atol=1e-9)
    np.testing.assert_allclose(acc.loc[acc.variant == "filter1_g", "e_hat"], 0.0, atol=1e-9)


def test_table1_has_a_row_per_variant_and_lap_and_the_lap_mean(race):
    trk, t, ned, passages = race
    rng = np.random.default_rng(3)
    ests = {v.key: _estimate(v.key, t, ned, (rng.uniform(0, 50), 0.0, 0.0)) for v in VARIANTS}
    acc = ev.accuracy_index(ests, trk, passages)
    # make lap 2 differ so the lap mean is a real mean
    acc.loc[acc.lap == 2, "e_hat"] += 10.0
    table = ev.table1(acc, trk.order)
    assert len(table) == len(VARIANTS) * (trk.laps + 1)
    assert list(table.columns) == ["algorithm", "lap", *trk.order, "average"]
    lap1 = table[table.lap == "1"].set_index("algorithm")
    mean = table[table.lap == "all"].set_index("algorithm")
    np.testing.assert_allclose(mean[list(trk.order)], lap1[list(trk.order)] + 5.0)
    np.testing.assert_allclose(mean["average"], mean[list(trk.order)].mean(axis=1))
    md = ev.table1_markdown(table, trk.order)
    worst = lap1["G1"].idxmax()
    assert f"| {worst} | *{lap1.loc[worst, 'G1']:.2f}*" in md
    assert "nan" not in md.lower()


def test_missing_passage_leaves_a_blank_not_nan(race):
    trk, t, ned, passages = race
    acc = ev.accuracy_index({"filter1": _estimate("filter1", t, ned)}, trk, passages[passages.gate_id != "G6"])
    table = ev.table1(acc, trk.order)
    assert table["G6"].isna().all()
    md = ev.table1_markdown(table, trk.order)
    assert "–" in md and "nan" not in md.lower()


def test_ellipse_coverage_is_099_for_a_consistent_estimate(race):
    trk, t, _, _ = race
    # independent Gaussian errors with the covariance the estimate claims: coverage ~ Binomial(n, 0.99)/n
    rng = np.random.default_rng(7)
    n = len(t)
    L = np.array([[4.0, 0.0, 0.0], [3.0, 2.0, 0.0], [0.0, 0.0, 1.0]])
    P = np.tile(L @ L.T, (n, 1, 1))
    truth = np.zeros((n, 3))
    est = _estimate("filter1", t, truth, P=P)
    est.x[:, 7:10] += rng.standard_normal((n, 3)) @ L.T
    errs = ev.truth_passage_errors({"filter1": est}, pd.DataFrame({"lap": [1], "gate_id": ["G1"], "time": [t[5]],
                                                                  "north": [0.0], "east": [0.0]}))
    summary = ev.truth_summary({"filter1": est}, t, truth, errs)
    sigma = np.sqrt(0.99 * 0.01 / n)
    assert abs(summary.loc[0, "ellipse099_coverage"] - 0.99) < 4 * sigma
    # an estimate claiming a 3x smaller standard deviation covers far less
    est.P_pos = P / 9.0
    assert ev.truth_summary({"filter1": est}, t, truth, errs).loc[0, "ellipse099_coverage"] < 0.8


def test_gps_flag_precision_and_recall_against_windows(race):
    _, t, ned, _ = race
    gps_time = t[::10]
    windows = [(10.0, 20.0)]
    p2 = np.where((t >= 15.0) & (t <= 25.0), 0.9, 0.1)  # flags [15, 25]: half right, half wrong
    est = _estimate("filter3", t, ned, prob=np.stack([1 - p2, p2], axis=1))
    precision, recall, n_flagged, n_actual = ev.gps_flag_scores(est, gps_time, windows)
    tp = np.sum((gps_time >= 15) & (gps_time <= 20))
    assert n_flagged == np.sum((gps_time >= 15) & (gps_time <= 25))
    assert n_actual == np.sum((gps_time >= 10) & (gps_time <= 20))
    assert precision == pytest.approx(tp / n_flagged)
    assert recall == pytest.approx(tp / n_actual)
    truth = SimpleNamespace(time=t, ned=ned, gps_time=gps_time, windows=windows,
                            passages=pd.DataFrame({"lap": [1], "gate_id": ["G1"], "time": [t[5]],
                                                   "north": [ned[5, 0]], "east": [ned[5, 1]]}))
    trk = synthetic.track()
    out = ev.evaluate({"filter3": est}, trk, truth.passages, truth)
    assert out.truth_summary.loc[0, "gps_flag_recall"] == pytest.approx(recall)
