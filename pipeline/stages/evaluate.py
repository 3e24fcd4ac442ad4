"""Evaluation of the variants: the paper's accuracy index ê (Table 1) and, on simulated races, errors vs truth.

ê (paper, Section 5.1 and Table 1): the horizontal Euclidean distance between
the estimated position at the instant of a gate passage and the gate's location
(the centre of its gate line).  The passage instants come from the video (the
vision stage), so ê needs no truth.  With truth (a simulated race) we also
report, per variant:

- the true error at each passage: |estimated - true| horizontal at the true passage time,
- the whole-path horizontal and 3-D RMSE against the truth,
- the share of time the 0.99 horizontal ellipse contains the truth (0.99 for a
  consistent estimator),
- for variants with model probabilities (the IMM), the detection of unreliable
  GPS at the GPS epochs: flagged when P(model 2) > 0.5, scored against the
  simulated unreliable windows (precision, recall).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.stages.ellipses import inside_ellipse
from pipeline.stages.results import Estimate

UNRELIABLE_THRESHOLD = 0.5  # P(model 2) above which the IMM calls the GPS unreliable


@dataclass
class Evaluation:
    accuracy: pd.DataFrame  # long: variant, label, lap, gate_id, time, e_hat
    table1: pd.DataFrame  # wide: label, lap, <gate ids...>, average (lap "all" = mean over laps)
    truth_errors: pd.DataFrame | None = None  # long: variant, label, lap, gate_id, error
    truth_summary: pd.DataFrame | None = None  # one row per variant
    table1_true_times: pd.DataFrame | None = None  # Table 1 with the true passage times (simulated races)


def accuracy_index(estimates: dict[str, Estimate], track, passages: pd.DataFrame) -> pd.DataFrame:
    """ê per variant and passage; ``passages`` has ``lap, gate_id, time`` (telemetry seconds)."""
    rows = []
    centres = np.array([track.gate(g).centre[:2] for g in passages["gate_id"]]).reshape(-1, 2)
    t = passages["time"].to_numpy(float)
    for est in estimates.values():
        inside = (t >= est.time[0]) & (t <= est.time[-1])
        pos = est.position_at(t)[:, :2]
        e_hat = np.where(inside, np.linalg.norm(pos - centres, axis=1), np.nan)
        rows.append(pd.DataFrame({
            "variant": est.variant.key, "label": est.variant.label, "lap": passages["lap"].to_numpy(int),
            "gate_id": passages["gate_id"].astype(str).to_numpy(), "time": t, "e_hat": e_hat,
        }))
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(
        columns=["variant", "label", "lap", "gate_id", "time", "e_hat"])


def table1(accuracy: pd.DataFrame, order) -> pd.DataFrame:
    """Table 1 layout: one row per variant and lap, one column per gate, and the average.

    Rows with lap ``"all"`` hold the mean over the laps of each gate.  A gate with
    no passage in a lap stays empty (NaN in memory, blank in the files).
    """
    labels = list(dict.fromkeys(accuracy["label"]))
    order = list(order)
    frames = []
    for lap in sorted(accuracy["lap"].unique()):
        wide = accuracy[accuracy["lap"] == lap].pivot_table(index="label", columns="gate_id", values="e_hat",
                                                             aggfunc="mean", dropna=False)
        wide = wide.reindex(index=labels, columns=order)
        wide.insert(0, "lap", str(lap))
        frames.append(wide)
    mean = accuracy.pivot_table(index="label", columns="gate_id", values="e_hat", aggfunc="mean", dropna=False)
    mean = mean.reindex(index=labels, columns=order)
    mean.insert(0, "lap", "all")
    frames.append(mean)
    out = pd.concat(frames)
    out["average"] = out[order].mean(axis=1, skipna=True)
    out.index.name = "algorithm"
    return out.reset_index()


def truth_passage_errors(estimates: dict[str, Estimate], truth_passages: pd.DataFrame) -> pd.DataFrame:
    """Horizontal distance from each estimate to the true position at the true passage times."""
    t = truth_passages["time"].to_numpy(float)
    true_ne = truth_passages[["north", "east"]].to_numpy(float)
    rows = []
    for est in estimates.values():
        err = np.linalg.norm(est.position_at(t)[:, :2] - true_ne, axis=1)
        err = np.where((t >= est.time[0]) & (t <= est.time[-1]), err, np.nan)
        rows.append(pd.DataFrame({"variant": est.variant.key, "label": est.variant.label,
                                  "lap": truth_passages["lap"].to_numpy(int),
                                  "gate_id": truth_passages["gate_id"].astype(str).to_numpy(), "time": t,
                                  "error": err}))
    return pd.concat(rows, ignore_index=True)


def in_windows(t: np.ndarray, windows) -> np.ndarray:
    """True where t falls in any of the ``[(start, end), ...]`` windows."""
    t = np.asarray(t, dtype=float)
    out = np.zeros(t.shape, bool)
    for start, end in windows:
        out |= (t >= start) & (t <= end)
    return out


def gps_flag_scores(est: Estimate, gps_time: np.ndarray, windows) -> tuple[float, float, int, int]:
    """Precision and recall of ``P(model 2) > 0.5`` at the GPS epochs against the unreliable windows.

    Returns (precision, recall, n_flagged, n_unreliable); precision is NaN when
    nothing was flagged, recall NaN when no epoch was unreliable.
    """
    t = np.asarray(gps_time, dtype=float)
    t = t[(t >= est.time[0]) & (t <= est.time[-1])]
    flagged = np.interp(t, est.time, est.model_prob[:, 1]) > UNRELIABLE_THRESHOLD
    actual = in_windows(t, windows)
    tp = int(np.sum(flagged & actual))
    precision = tp / flagged.sum() if flagged.any() else float("nan")
    recall = tp / actual.sum() if actual.any() else float("nan")
    return float(precision), float(recall), int(flagged.sum()), int(actual.sum())


def in_gaps(time: np.ndarray, t: np.ndarray) -> np.ndarray:
    """True at the instants ``t`` inside a step of ``time`` longer than GAP_FACTOR (3) of its median steps: a
    logger dropout (the run cuts the log there, pipeline.stages.segments); the estimate has no sample there
    and is not scored there."""
    from pipeline.io.telemetry import GAP_FACTOR

    if len(time) < 2:
        return np.zeros(len(t), bool)
    steps = np.diff(time)
    k = np.clip(np.searchsorted(time, t, side="right") - 1, 0, len(time) - 2)
    return (steps[k] > GAP_FACTOR * np.median(steps)) & (t > time[k]) & (t < time[k + 1])


def truth_summary(estimates: dict[str, Estimate], truth_time, truth_ned, passage_errors: pd.DataFrame,
                  gps_time=None, windows=(), truth_wind=None) -> pd.DataFrame:
    """One row per variant: passage error, whole-path RMSE, 0.99 ellipse coverage, GPS flag precision/recall and,
    for the variants with wind states and a truth with wind, the RMSE of the horizontal wind [m/s]."""
    truth_time = np.asarray(truth_time, dtype=float)
    truth_ned = np.asarray(truth_ned, dtype=float)
    rows = []
    for est in estimates.values():
        sel = (truth_time >= est.time[0]) & (truth_time <= est.time[-1]) & ~in_gaps(est.time, truth_time)
        tt, tn = truth_time[sel], truth_ned[sel]
        pos = est.position_at(tt)
        d = pos - tn
        cover = inside_ellipse(d[:, :2], est.P_pos_at(tt))
        row = {
            "variant": est.variant.key, "label": est.variant.label,
            "passage_error_mean": float(np.nanmean(passage_errors.loc[passage_errors["variant"] == est.variant.key,
                                                                      "error"])),
            "rmse_horizontal": float(np.sqrt(np.mean(np.sum(d[:, :2] ** 2, axis=1)))),
            "rmse_3d": float(np.sqrt(np.mean(np.sum(d**2, axis=1)))),
            "ellipse099_coverage": float(np.mean(cover)),
            "gps_flag_precision": np.nan, "gps_flag_recall": np.nan, "wind_rmse": np.nan,
        }
        if est.wind is not None and truth_wind is not None:
            w = np.stack([np.interp(tt, est.time, est.wind[:, i]) for i in range(2)], axis=1)
            row["wind_rmse"] = float(np.sqrt(np.mean(np.sum((w - np.asarray(truth_wind)[sel]) ** 2, axis=1))))
        if est.model_prob is not None and gps_time is not None:
            row["gps_flag_precision"], row["gps_flag_recall"], _, _ = gps_flag_scores(est, gps_time, windows)
        rows.append(row)
    return pd.DataFrame(rows)


def evaluate(estimates: dict[str, Estimate], track, passages: pd.DataFrame, truth=None) -> Evaluation:
    """All the numbers of a run.  ``truth`` (optional) has ``time, ned, passages, gps_time, windows``."""
    acc = accuracy_index(estimates, track, passages)
    ev = Evaluation(accuracy=acc, table1=table1(acc, track.order))
    if truth is not None:
        ev.truth_errors = truth_passage_errors(estimates, truth.passages)
        ev.table1_true_times = table1(accuracy_index(estimates, track, truth.passages), track.order)
        ev.truth_summary = truth_summary(estimates, truth.time, truth.ned, ev.truth_errors,
                                         truth.gps_time, truth.windows, getattr(truth, "wind", None))
    return ev


# ---- output ------------------------------------------------------------------------------------------------


def _fmt(v, digits=2) -> str:
    return "–" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{digits}f}"


def table1_markdown(table: pd.DataFrame, order) -> str:
    """Markdown like the paper's Table 1, per lap: best per gate in bold, worst in italics."""
    order = list(order)
    cols = order + ["average"]
    if table.empty:
        return "No gate passage was found, so the accuracy index ê could not be computed.\n"
    parts = []
    laps = list(dict.fromkeys(table["lap"]))
    if len(laps) == 2:  # one lap: its mean over the laps is itself
        laps = laps[:1]
    for lap in laps:
        sub = table[table["lap"] == lap]
        title = "Mean over the laps" if lap == "all" else f"Lap {lap}"
        parts.append(f"**{title}**: accuracy index ê [m], distance from the estimated position at the passage "
                     "time to the gate (best per gate in bold, worst in italics)\n")
        parts.append("| Algorithm | " + " | ".join(f"Gate {g}" if not str(g).startswith("G") else f"Gate {g[1:]}"
                                                  for g in order) + " | Average |")
        parts.append("|---|" + "---:|" * len(cols))
        best = {c: sub[c].min() for c in cols}
        worst = {c: sub[c].max() for c in cols}
        for _, r in sub.iterrows():
            cells = []
            for c in cols:
                s = _fmt(r[c])
                if np.isfinite(r[c]) and len(sub) > 1:
                    if r[c] == best[c]:
                        s = f"**{s}**"
                    elif r[c] == worst[c]:
                        s = f"*{s}*"
                cells.append(s)
            parts.append(f"| {r['algorithm']} | " + " | ".join(cells) + " |")
        parts.append("")
    return "\n".join(parts)


def summary_markdown(summary: pd.DataFrame) -> str:
    lines = ["| Algorithm | true error at passages [m] | RMSE horiz. [m] | RMSE 3-D [m] | 0.99 ellipse holds truth "
             "| GPS flag precision | GPS flag recall | wind RMSE [m/s] |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for _, r in summary.iterrows():
        lines.append(f"| {r['label']} | {_fmt(r['passage_error_mean'])} | {_fmt(r['rmse_horizontal'])} | "
                     f"{_fmt(r['rmse_3d'])} | {_fmt(100 * r['ellipse099_coverage'], 1)} % | "
                     f"{_fmt(r['gps_flag_precision'])} | {_fmt(r['gps_flag_recall'])} | "
                     f"{_fmt(r.get('wind_rmse', np.nan))} |")
    return "\n".join(lines) + "\n"
