"""Report of a run: PNG plots like the paper's Figures 3-5 and a Markdown page linking them and the tables.

- ``paths_filters.png``, ``paths_smoothers.png``: the horizontal paths (east right,
  north up) with the gates and the 0.99 ellipses at the gate passages (Figures 3 and 5),
- ``model_probability.png``: the IMM's model probabilities over time (Figure 4),
  with the simulated unreliable-GPS windows shaded when known,
- ``errors.png`` (simulated races): horizontal error against the truth over time,
- ``wind.png`` (variants with wind states): the estimated wind north / east over time, with the
  simulator's wind when known.

Every file is written atomically (pipeline.io).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline.io.atomic import atomic_path, write_text  # noqa: E402
from pipeline.stages.ellipses import ellipse_outline, horizontal_ellipses  # noqa: E402
from pipeline.stages.evaluate import Evaluation, summary_markdown, table1_markdown  # noqa: E402
from pipeline.stages.results import Estimate  # noqa: E402

GATE_COLOURS = {"blue": "#1f4fe0", "red": "#d62728"}
FAMILY_COLOURS = {"ukf": "#1f77b4", "aukf": "#2ca02c", "imm": "#9467bd", "graph": "#d62728"}


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)
    return path


def _draw_track(ax, track) -> None:
    for gid in track.order:
        gate = track.gate(gid)
        p = gate.pylons
        ax.plot(p[:, 1], p[:, 0], "-", color="0.55", lw=1.0, zorder=2)
        ax.plot(p[:, 1], p[:, 0], "o", color=GATE_COLOURS.get(gate.colour, "0.3"), ms=3.5, zorder=3)
        c = gate.centre
        ax.annotate(gid, (c[1], c[0]), textcoords="offset points", xytext=(6, 4), fontsize=8)


def _shade(ax, windows) -> None:
    for i, (start, end) in enumerate(windows):
        ax.axvspan(start, end, color="#d62728", alpha=0.12, lw=0, label="GPS jammed (simulated)" if i == 0 else None)


PROFILE_TEXT = {
    "paper": "the paper's filters exactly: no innovation gate, IMM model 2 = GPS R x100",
    "robust": "every sample gated at the sensor specs' innovation_gate sigma, IMM model 2 from the jamming budget, "
              "model likelihood from every sensor, backward IMM from the forward filter's final model probabilities",
}


def plot_paths(path: Path, estimates: list[Estimate], track, passages: pd.DataFrame, title: str,
               truth_ned: np.ndarray | None = None) -> Path:
    """Horizontal paths with the gates and each variant's 0.99 ellipses at the passage times (Figs. 3, 5)."""
    fig, ax = plt.subplots(figsize=(9, 9))
    _draw_track(ax, track)
    if truth_ned is not None:
        ax.plot(truth_ned[:, 1], truth_ned[:, 0], "-", color="k", lw=0.8, label="truth", zorder=4)
    t_pass = passages["time"].to_numpy(float)
    for est in estimates:
        colour = FAMILY_COLOURS[est.variant.filter]
        style = "-" if est.variant.camera else "--"
        ax.plot(est.x[:, 8], est.x[:, 7], style, color=colour, lw=1.0, label=est.variant.label, zorder=5)
        t = t_pass[(t_pass >= est.time[0]) & (t_pass <= est.time[-1])]
        if len(t):
            half, angle = horizontal_ellipses(est.P_pos_at(t))
            centres = est.position_at(t)
            for c, h, a in zip(centres, half, angle, strict=True):
                pts = ellipse_outline(c, h, a)
                ax.plot(pts[:, 1], pts[:, 0], "-", color=colour, lw=0.7, alpha=0.8, zorder=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{title}: paths, gates and 0.99 ellipses at the passages")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def plot_model_probability(path: Path, estimates: list[Estimate], windows=(), passages: pd.DataFrame | None = None
                           ) -> Path:
    """P(model 1: GPS reliable) and P(model 2: GPS unreliable) over time (Fig. 4)."""
    fig, axes = plt.subplots(len(estimates), 1, figsize=(11, 2.6 * len(estimates)), sharex=True, squeeze=False)
    for ax, est in zip(axes[:, 0], estimates, strict=True):
        _shade(ax, windows)
        if passages is not None:
            for t in passages["time"]:
                ax.axvline(t, color="0.6", lw=0.5, ls=":")
        ax.plot(est.time, est.model_prob[:, 0], color="#2ca02c", lw=1.0, label="model 1: GPS reliable")
        ax.plot(est.time, est.model_prob[:, 1], color="#d62728", lw=1.0, label="model 2: GPS unreliable")
        ax.axhline(0.5, color="k", lw=0.5, ls="--")
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel("probability")
        ax.set_title(est.variant.label, fontsize=10)
        ax.legend(loc="center left", fontsize=8, framealpha=0.9)
    axes[-1, 0].set_xlabel("time [s] (dotted: gate passages)")
    return _save(fig, path)


def plot_errors(path: Path, estimates: list[Estimate], truth_time, truth_ned, windows=()) -> Path:
    """Horizontal error against the truth over time, one line per variant (log scale)."""
    fig, ax = plt.subplots(figsize=(11, 5))
    _shade(ax, windows)
    for est in estimates:
        sel = (truth_time >= est.time[0]) & (truth_time <= est.time[-1])
        err = np.linalg.norm(est.position_at(truth_time[sel])[:, :2] - truth_ned[sel, :2], axis=1)
        style = "-" if est.variant.camera else "--"
        lw = 1.2 if est.variant.smoothed else 0.8
        ax.semilogy(truth_time[sel], np.maximum(err, 1e-2), style, lw=lw, color=FAMILY_COLOURS[est.variant.filter],
                    alpha=0.9 if est.variant.smoothed else 0.6, label=est.variant.label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("horizontal error vs truth [m]")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(ncol=4, fontsize=7)
    return _save(fig, path)


def plot_wind(path: Path, estimates: list[Estimate], truth_time=None, truth_wind=None, windows=()) -> Path:
    """The wind states (north, east) of the variants that carry them, and the true wind when known."""
    fig, axes = plt.subplots(2, 1, figsize=(11, 5), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, ("north", "east"), strict=True)):
        _shade(ax, windows)
        if truth_wind is not None:
            ax.plot(truth_time, truth_wind[:, i], color="k", lw=0.8, label="truth")
        for est in estimates:
            style = "-" if est.variant.camera else "--"
            ax.plot(est.time, est.wind[:, i], style, lw=1.0, color=FAMILY_COLOURS[est.variant.filter],
                    alpha=0.9 if est.variant.smoothed else 0.6, label=est.variant.label)
        ax.set_ylabel(f"wind {name} [m/s]")
        ax.grid(True, lw=0.3)
    axes[0].legend(ncol=4, fontsize=7)
    axes[-1].set_xlabel("time [s] (velocity of the air, NED)")
    return _save(fig, path)


def wind_markdown(estimates: dict[str, Estimate]) -> str:
    """Per variant with wind states: the mean estimated wind (speed, direction it blows from) and the final sigma."""
    lines = ["| Algorithm | mean wind [m/s] | from [deg] | north [m/s] | east [m/s] | final sigma N / E [m/s] |",
             "|---|---:|---:|---:|---:|---:|"]
    for e in estimates.values():
        if e.wind is None:
            continue
        n, east = e.wind.mean(axis=0)
        frm = np.degrees(np.arctan2(-east, -n)) % 360.0
        sig = np.sqrt(np.diagonal(e.P_wind[-1])) if e.P_wind is not None else (np.nan, np.nan)
        lines.append(f"| {e.variant.label} | {np.hypot(n, east):.1f} | {frm:.0f} | {n:.1f} | {east:.1f} | "
                     f"{sig[0]:.2f} / {sig[1]:.2f} |")
    return "\n".join(lines) + "\n"


def rejections_markdown(estimates: dict[str, Estimate]) -> str:
    """Samples per stream the innovation gate rejected, per variant (forward run / smoother's backward run)."""
    streams = sorted({s for e in estimates.values() for s in e.rejected})
    if not streams:
        return "No run reported gate statistics.\n"
    fusion = any(e.fusion_unfused is not None for e in estimates.values())
    head = streams + (["fusion: rows not fused"] if fusion else [])
    lines = ["| Algorithm | " + " | ".join(head) + " |", "|---|" + "---:|" * len(head)]
    for e in estimates.values():
        cells = []
        for s in streams:
            n = e.rejected.get(s, 0)
            cells.append(f"{n} / {e.rejected_backward.get(s, 0)}" if e.rejected_backward is not None else f"{n}")
        if fusion:  # the smoother's fusion gate: rows where part of the backward estimate disagreed (docs/smoother.md)
            cells.append("" if e.fusion_unfused is None else f"{e.fusion_unfused} of {len(e.time)}")
        lines.append(f"| {e.variant.label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_report(out: Path, evaluation: Evaluation, estimates: dict[str, Estimate], track, passages: pd.DataFrame,
                 truth=None, notes: list[str] | None = None, timings: dict[str, float] | None = None,
                 profile: str | None = None, extra_tables: dict[str, Evaluation] | None = None) -> Path:
    """Plots, table files and ``report.md`` in ``out``; returns the report's path."""
    out = Path(out)
    ests = list(estimates.values())
    truth_ned = None if truth is None else truth.ned
    windows = () if truth is None else truth.windows
    figures = []
    filters = [e for e in ests if not e.variant.smoothed]
    smoothers = [e for e in ests if e.variant.smoothed]
    if filters:
        figures.append(("Filters", plot_paths(out / "paths_filters.png", filters, track, passages, "Filters",
                                               truth_ned)))
    if smoothers:
        figures.append(("Smoothers", plot_paths(out / "paths_smoothers.png", smoothers, track, passages,
                                                 "Smoothers", truth_ned)))
    imm = [e for e in ests if e.model_prob is not None and not e.variant.smoothed]
    if imm:
        figures.append(("Model probability (IMM)", plot_model_probability(out / "model_probability.png", imm,
                                                                          windows, passages)))
    if truth is not None:
        figures.append(("Error against the truth", plot_errors(out / "errors.png", ests, truth.time, truth.ned,
                                                               windows)))
    windy = [e for e in ests if e.wind is not None]
    if windy:
        truth_wind = None if truth is None else getattr(truth, "wind", None)
        figures.append(("Wind", plot_wind(out / "wind.png", windy, None if truth is None else truth.time,
                                          truth_wind, windows)))

    lines = [f"# racepath run: {track.name}", ""]
    if profile is not None:
        lines.append(f"- estimation profile: **{profile}** ({PROFILE_TEXT.get(profile, '')})")
    for note in notes or []:
        lines.append(f"- {note}")
    lines += ["", "## Table 1: accuracy index ê", "",
              "ê is the horizontal distance from the estimated position at the passage time (from the video) to "
              "the gate centre, as in the paper's Table 1. Files: [table1.csv](table1.csv), [table1.md](table1.md).",
              "", table1_markdown(evaluation.table1, track.order)]
    if evaluation.table1_true_times is not None:
        lines += ["### The same index at the true passage times", "",
                  "ê with the simulator's passage times instead of the video's: it separates the estimators from "
                  "the vision stage's timing (and covers gates the video missed). Files: "
                  "[table1_true_times.csv](table1_true_times.csv), [table1_true_times.md](table1_true_times.md).",
                  "", table1_markdown(evaluation.table1_true_times, track.order)]
    for name, ev in (extra_tables or {}).items():
        lines += [f"### Table 1 with the {name} profile", "",
                  f"The same variants estimated with the {name} profile ({PROFILE_TEXT.get(name, '')}). Files: "
                  f"[table1_{name}.csv](table1_{name}.csv), [table1_{name}.md](table1_{name}.md).", "",
                  table1_markdown(ev.table1, track.order)]
        if ev.truth_summary is not None:
            lines += ["", summary_markdown(ev.truth_summary)]
    lines += ["## Innovation gate", "",
              "Samples per sensor that failed the chi-square test of their normalised innovation and were not "
              "assimilated (smoothers: forward run / backward run). The paper profile has no gate (all 0).", "",
              rejections_markdown(estimates)]
    if windy:
        lines += ["## Wind", "",
                  "The wind states (robust profile): the air mass's horizontal velocity, which makes the pitot's TAS "
                  "an airspeed. Mean over the run, the direction it blows from, and the final 1-sigma. Figure: "
                  "wind.png (below).", "", wind_markdown(estimates)]
    if evaluation.truth_summary is not None:
        lines += ["## Against the simulated truth", "",
                  "Per variant: mean true horizontal error at the true passage times, whole-path RMSE, the share of "
                  "time the 0.99 horizontal ellipse contains the truth, and the IMM's unreliable-GPS flag "
                  "(P(model 2) > 0.5 at the GPS epochs) against the simulated jammed windows. Files: "
                  "[truth_summary.csv](truth_summary.csv), [truth_errors.csv](truth_errors.csv).", "",
                  summary_markdown(evaluation.truth_summary)]
    if timings:
        lines += ["## Stage timings", "", "| stage | wall time [s] |", "|---|---:|"]
        lines += [f"| {k} | {v:.2f} |" for k, v in timings.items()]
        lines.append("")
    lines += ["## Figures", ""]
    for title, path in figures:
        lines += [f"### {title}", "", f"![{title}]({path.name})", ""]
    lines += ["## Recording", "", "Every stage is in [racepath.rrd](racepath.rrd): open it with `rerun racepath.rrd`.",
              ""]
    report = out / "report.md"
    write_text(report, "\n".join(lines))
    return report


def write_tables(out: Path, evaluation: Evaluation, track, suffix: str = "") -> list[Path]:
    """table1.csv/.md, accuracy.csv (long form) and, with truth, truth_errors.csv and truth_summary.csv.

    ``suffix`` goes before each extension (``table1_paper.csv`` for a second profile's tables).
    Missing values (a gate not passed in a lap) are blank cells, never "nan".
    """
    out = Path(out)
    paths = []
    write_table_csv = _csv_writer(out)
    for stem, frame in (("table1", evaluation.table1), ("table1_true_times", evaluation.table1_true_times)):
        if frame is None:
            continue
        paths.append(write_table_csv(f"{stem}{suffix}.csv", frame))
        md = out / f"{stem}{suffix}.md"
        write_text(md, table1_markdown(frame, track.order))
        paths.append(md)
    paths.append(write_table_csv(f"accuracy{suffix}.csv", evaluation.accuracy))
    if evaluation.truth_errors is not None:
        paths.append(write_table_csv(f"truth_errors{suffix}.csv", evaluation.truth_errors))
        paths.append(write_table_csv(f"truth_summary{suffix}.csv", evaluation.truth_summary))
    return paths


def _csv_writer(out: Path):
    def write(name: str, frame: pd.DataFrame) -> Path:
        path = out / name
        with atomic_path(path) as tmp:
            frame.to_csv(tmp, index=False, float_format="%.4f", na_rep="")
        return path

    return write
