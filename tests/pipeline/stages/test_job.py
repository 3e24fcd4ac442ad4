"""The run folder is published all at once: a failing stage leaves the previous run untouched."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.stages import job as job_stage
from pipeline.stages.results import VARIANT_BY_KEY, VisionOutput
from tests.support import synthetic

FEW = [VARIANT_BY_KEY[k] for k in ("filter1", "filter3_g", "smoother3_g")]


@pytest.fixture()
def job(monkeypatch):
    """run_job on synthetic results: the estimation stage is replaced by the synthetic estimates."""
    rng = np.random.default_rng(2)
    trk = synthetic.track()
    t, ned, p = synthetic.truth_path(trk)
    tel = synthetic.telemetry(t, ned, rng)
    estimates = synthetic.fake_estimates(t, ned)
    monkeypatch.setattr(job_stage.estimate_stage, "build_problem", lambda *a, **k: None)
    monkeypatch.setattr(job_stage.estimate_stage, "run_variants",
                        lambda problem, variants, jobs=1, progress=None: {v.key: estimates[v.key] for v in variants})
    fixes = pd.DataFrame({"time": p.time, "gate_id": p.gate_id, "lap": p.lap, "north": p.ned[:, 0],
                          "east": p.ned[:, 1], "cov_nn": 1.0, "cov_ne": 0.0, "cov_ee": 1.0, "frame_first": 0,
                          "frame_last": 1, "confidence": 0.9, "lateral_offset": 0.0, "sigma_time": 0.002,
                          "speed": 80.0})
    return trk, tel, VisionOutput(fixes=fixes)


def test_run_publishes_every_output_and_leaves_no_staging(tmp_path, job):
    trk, tel, vision = job
    res = job_stage.run_job(tmp_path / "out", trk, tel, vision, variants=FEW)
    names = {p.relative_to(tmp_path / "out").as_posix() for p in (tmp_path / "out").rglob("*") if p.is_file()}
    assert {"racepath.rrd", "table1.csv", "table1.md", "report.md", "fixes.csv", "estimates/filter3_g.parquet",
            "paths_filters.png", "model_probability.png"} <= names
    assert {p.relative_to(tmp_path / "out").as_posix() for p in res.files} == names
    assert not any(n.startswith(".") or "/." in n for n in names)


def test_failing_stage_changes_nothing_in_the_run_folder(tmp_path, job, monkeypatch):
    trk, tel, vision = job
    out = tmp_path / "out"
    job_stage.run_job(out, trk, tel, vision, variants=FEW)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def broken(*args, **kwargs):
        raise RuntimeError("plotting failed")

    monkeypatch.setattr(job_stage.report_stage, "write_report", broken)
    with pytest.raises(RuntimeError):
        job_stage.run_job(out, trk, tel, vision, variants=FEW)
    after = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


def test_profile_both_writes_the_paper_table_beside_the_robust_one_and_the_report_names_it(tmp_path, job):
    trk, tel, vision = job
    out = tmp_path / "out"
    job_stage.run_job(out, trk, tel, vision, variants=FEW, profile="both")
    assert (out / "table1.csv").exists() and (out / "table1_paper.csv").exists() and (out / "table1_paper.md").exists()
    report = (out / "report.md").read_text()
    assert "estimation profile: **robust**" in report and "Table 1 with the paper profile" in report
    assert "## Innovation gate" in report


def test_a_rerun_replaces_the_previous_result_set_without_stale_files(tmp_path, job):
    """Before: a run with camera fixes, then one without, left the first run's fixes.csv and
    estimates/filter3_g.parquet beside a report saying 0 fixes (issue 16 item 4)."""
    trk, tel, vision = job
    out = tmp_path / "out"
    job_stage.run_job(out, trk, tel, vision, variants=FEW)
    assert (out / "fixes.csv").is_file() and (out / "estimates" / "filter3_g.parquet").is_file()
    no_fixes = VisionOutput(fixes=vision.fixes.iloc[:0])
    res = job_stage.run_job(out, trk, tel, no_fixes, variants=[VARIANT_BY_KEY["filter1"]])
    names = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert names == {p.relative_to(out).as_posix() for p in res.files}
    assert "fixes.csv" not in names and "estimates/filter3_g.parquet" not in names
    assert set((out / "manifest.txt").read_text().split()) | {"manifest.txt"} == names


def _bearings(trk, n_frames=10):
    """A small bearings table: two pylons of the first gate seen in each of ``n_frames`` frames."""
    from pipeline.io.bearings import BEARING_COLUMNS

    gid = trk.order[0]
    base = trk.gates[gid].pylons
    rows = []
    for f in range(n_frames):
        for k in range(2):
            rows.append({"time": 1.0 + f / 30.0, "frame": f, "gate_id": gid, "lap": 1, "pylon": k,
                         "base_x": 1.0, "base_y": 0.0, "base_z": 0.0, "top_x": 0.0, "top_y": 0.0, "top_z": -1.0,
                         "north": base[k][0], "east": base[k][1], "base_down": 0.0, "top_north": base[k][0],
                         "top_east": base[k][1], "top_down": -25.0,
                         "lever_x": 0.0, "lever_y": 0.0, "lever_z": 0.0, "sigma_cross_base": 2e-3,
                         "sigma_cross_top": 2e-3, "sigma_along_base": 3e-3, "sigma_along_top": 3e-3, "rho_cross": 0.0,
                         "dt_base": 0.0, "dt_top": 0.0, "confidence": 0.9})
    return pd.DataFrame(rows).astype(BEARING_COLUMNS)


def test_bearings_are_published_and_drawn_and_their_variants_run(tmp_path, job):
    trk, tel, vision = job
    vision.bearings = _bearings(trk)
    vision.frame_times = 1.0 + np.arange(30) / 30.0
    wanted = FEW + [VARIANT_BY_KEY["smoother3_bg"]]
    res = job_stage.run_job(tmp_path / "out", trk, tel, vision, variants=wanted)
    assert (tmp_path / "out" / "bearings.csv").is_file()
    assert "smoother3_bg" in res.estimates
    assert res.rrd_rows.get("world/bearings", 0) == 1 + 30  # its style, then one partition per video frame


def test_without_bearings_the_b_variants_are_left_out(tmp_path, job):
    trk, tel, vision = job
    wanted = FEW + [VARIANT_BY_KEY["smoother3_bg"]]
    res = job_stage.run_job(tmp_path / "out", trk, tel, vision, variants=wanted)
    assert "smoother3_bg" not in res.estimates and not (tmp_path / "out" / "bearings.csv").exists()
