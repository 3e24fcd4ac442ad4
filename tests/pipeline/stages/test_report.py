"""The report writes its plots, tables and a Markdown page linking every one of them."""

from __future__ import annotations

import re
from types import SimpleNamespace

import pandas as pd
from PIL import Image

from pipeline.stages import evaluate, report
from tests.support import synthetic


def test_report_links_every_plot_and_table_it_writes(tmp_path):
    trk = synthetic.track()
    t, ned, p = synthetic.truth_path(trk)
    passages = pd.DataFrame({"lap": p.lap, "gate_id": p.gate_id, "time": p.time, "north": p.ned[:, 0],
                             "east": p.ned[:, 1]})
    ests = {k: e for k, e in synthetic.fake_estimates(t, ned).items()
            if k in ("filter1", "smoother1", "filter3", "filter3_g", "smoother3_g")}
    truth = SimpleNamespace(time=t, ned=ned, passages=passages, gps_time=t[::10], windows=[(10.0, 20.0)])
    ev = evaluate.evaluate(ests, trk, passages, truth)
    tables = report.write_tables(tmp_path, ev, trk)
    md = report.write_report(tmp_path, ev, ests, trk, passages, truth, timings={"estimate": 1.0})
    text = md.read_text()
    linked = set(re.findall(r"\]\(([^)]+)\)", text))
    pngs = {f.name for f in tmp_path.glob("*.png")}
    assert pngs == {"paths_filters.png", "paths_smoothers.png", "model_probability.png", "errors.png"}
    assert pngs <= linked
    assert {"table1.csv", "table1.md", "truth_summary.csv", "truth_errors.csv"} <= linked
    assert {x.name for x in tables} <= {f.name for f in tmp_path.iterdir()}
    for png in pngs:
        with Image.open(tmp_path / png) as img:
            assert img.size[0] > 300 and img.size[1] > 200
    assert not list(tmp_path.glob(".*tmp*")), "temporary files left behind"
    assert "nan" not in (tmp_path / "table1.csv").read_text().lower()
