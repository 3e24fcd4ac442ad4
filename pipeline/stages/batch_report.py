"""What a batch adds up to: per flight and variant the Table 1 average and truth metrics; for a
Monte Carlo study the RMSE distribution, 0.99 coverage, average NEES and NIS in their chi-square
bands, and divergences.  Files: ``batch_summary.csv``, ``batch_consistency.csv``,
``batch_report.md``, ``batch_rmse.png``, ``batch_errors.csv``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy.stats import chi2  # noqa: E402

from pipeline.io.atomic import atomic_path, write_table, write_text  # noqa: E402

CONFIDENCE = 0.99
POS_DOF = 3


def summary_frame(results: list[dict]) -> pd.DataFrame:
    rows = []
    for r in results:
        if r.get("status") != "ok":
            continue
        if r["kind"] == "flight":
            variants = set(r["truth"]) | {k for k in r["runtime_s"]}
            for key in variants:
                t = r["truth"].get(key, {})
                rows.append({"name": r["name"], "kind": "flight", "scenario": "", "variant": key,
                             "rmse_horizontal": t.get("rmse_horizontal"),
                             "ellipse099_coverage": t.get("ellipse099_coverage"),
                             "gps_flag_precision": t.get("gps_flag_precision"),
                             "gps_flag_recall": t.get("gps_flag_recall"), "diverged": None,
                             "runtime_s": r["runtime_s"].get(key)})
        else:
            for key, v in r["variants"].items():
                rows.append({"name": r["name"], "kind": "race", "scenario": r["scenario_name"], "variant": key,
                             "rmse_horizontal": v.get("rmse_horizontal"),
                             "ellipse099_coverage": v.get("ellipse099_coverage"),
                             "gps_flag_precision": v.get("gps_flag_precision"),
                             "gps_flag_recall": v.get("gps_flag_recall"), "diverged": v["diverged"],
                             "runtime_s": v.get("runtime_s")})
    return pd.DataFrame(rows, columns=["name", "kind", "scenario", "variant", "rmse_horizontal",
                                       "ellipse099_coverage", "gps_flag_precision", "gps_flag_recall", "diverged",
                                       "runtime_s"])


def consistency_frame(results: list[dict]) -> pd.DataFrame:
    """Per scenario and variant: the average NEES over the N races at each grid second (Bar-Shalom's
    ANEES), the fraction of seconds inside the two-sided 99 % band chi2(3N)/N, its mean; and each
    sensor's NIS per degree of freedom, averaged over every sample of every race (n samples of m dof),
    against its 99 % band chi2(m n)/(m n).  ``sim_noise``: what the simulated sensors' errors came from."""
    races = [r for r in results if r.get("status") == "ok" and r["kind"] == "race"]
    modes = {}
    for r in races:
        modes.setdefault(r["scenario_name"], set()).add(r.get("sim_noise", "scenario"))
    rows = []
    for (scen, key), group in _by_variant(races).items():
        n_races = len(group)
        lo, hi = chi2.ppf([(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2], POS_DOF * n_races) / n_races
        per_second: dict[int, list[float]] = {}
        for nees in group:
            for i, q in enumerate(nees["nees"]):
                per_second.setdefault(i, []).append(q)
        full = np.array([np.mean(v) for v in per_second.values() if len(v) == n_races])
        row = {"scenario": scen, "sim_noise": "+".join(sorted(modes[scen])), "variant": key, "races": n_races,
               "anees_mean": float(np.mean(full)), "anees_band_lo": lo, "anees_band_hi": hi,
               "anees_inside": float(np.mean((full >= lo) & (full <= hi))), "seconds": len(full)}
        row.update(_split_anees(group))
        sensors = sorted({s for g in group for s in g["nis"]})
        for s in sensors:
            items = [g["nis"][s] for g in group if s in g["nis"]]
            n = sum(i["n"] for i in items)
            dof = items[0]["dof"]
            per_dof = sum(i["mean"] * i["n"] for i in items) / n / dof
            b = chi2.ppf([(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2], dof * n) / (dof * n)
            row[f"nis_{s}_dof"] = dof
            row[f"nis_{s}_per_dof"] = per_dof
            row[f"nis_{s}_band_lo"], row[f"nis_{s}_band_hi"] = float(b[0]), float(b[1])
            row[f"nis_{s}_inside"] = bool(b[0] <= per_dof <= b[1])
        rows.append(row)
    return pd.DataFrame(rows)


def _split_anees(group: list[dict]) -> dict:
    """ANEES over the fault-free seconds and over the seconds inside an unreliable-GPS window, apart.

    A NEES test asks whether a filter's covariance is right for the world it models; inside a jam the truth
    is outside the model of a filter without a GPS fault model (Filter 1 and 2 by design), so one average
    over both mixes a consistency test with a fault test (docs/estimation.md, "Monte Carlo credibility").
    At each grid second the races of that kind there (n of them) are averaged, against chi2(3 n)/n; the mean
    over those seconds and the fraction inside their band.  NaN for races recorded without the flags."""
    out = {}
    if not all("nees_jammed" in g for g in group):
        return {f"anees_{k}{x}": np.nan for k in ("clean", "jammed") for x in ("", "_inside", "_seconds")}
    for kind, flag in (("clean", False), ("jammed", True)):
        per_second: dict[int, list[float]] = {}
        for g in group:
            for i, (q, j) in enumerate(zip(g["nees"], g["nees_jammed"], strict=True)):
                if j == flag:
                    per_second.setdefault(i, []).append(q)
        means = np.array([np.mean(v) for v in per_second.values()])
        n = np.array([len(v) for v in per_second.values()])
        lo, hi = (chi2.ppf([(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2], POS_DOF * n[:, None]).T / n
                  if len(n) else (np.zeros(0), np.zeros(0)))
        out[f"anees_{kind}"] = float(np.mean(means)) if len(means) else np.nan
        out[f"anees_{kind}_inside"] = float(np.mean((means >= lo) & (means <= hi))) if len(means) else np.nan
        out[f"anees_{kind}_seconds"] = len(means)
    return out


def _nis_table(cons: pd.DataFrame) -> pd.DataFrame:
    """The filters' NIS per dof, one column per sensor: 'value [band lo, hi]' (smoothers have no innovations)."""
    sensors = [c[4:-8] for c in cons.columns if c.startswith("nis_") and c.endswith("_per_dof")]
    table = cons[["scenario", "variant"]].copy()
    for s in sensors:
        v, lo, hi = (cons[f"nis_{s}{x}"] for x in ("_per_dof", "_band_lo", "_band_hi"))
        dof = cons[f"nis_{s}_dof"]
        table[f"{s} ({int(dof.dropna().iloc[0])} dof)"] = [
            "" if a != a else f"{a:.3g} [{b:.3g}, {c:.3g}]" for a, b, c in zip(v, lo, hi, strict=True)]
    return table[[bool(any(cell for cell in row[2:])) for row in table.itertuples(index=False)]]


def _by_variant(races):
    out: dict[tuple, list] = {}
    for r in races:
        for key, v in r["variants"].items():
            out.setdefault((r["scenario_name"], key), []).append(v)
    return out


def _percentiles(summary: pd.DataFrame) -> pd.DataFrame:
    races = summary[summary["kind"] == "race"]
    if not len(races):
        return pd.DataFrame()
    g = races.groupby(["scenario", "variant"])
    return pd.DataFrame({
        "races": g.size(), "rmse_p50": g["rmse_horizontal"].median(),
        "rmse_p90": g["rmse_horizontal"].quantile(0.9), "rmse_max": g["rmse_horizontal"].max(),
        "coverage_mean": g["ellipse099_coverage"].mean(), "divergences": g["diverged"].sum(),
    }).reset_index()  # fmt: skip


def _plot(out: Path, summary: pd.DataFrame) -> bool:
    data = summary.dropna(subset=["rmse_horizontal"])
    if not len(data):
        return False
    keys = list(dict.fromkeys(data["variant"]))
    fig, ax = plt.subplots(figsize=(max(6, 0.8 * len(keys)), 4))
    ax.boxplot([data.loc[data["variant"] == k, "rmse_horizontal"].to_numpy(float) for k in keys], showfliers=True)
    ax.set_xticks(range(1, len(keys) + 1), keys, rotation=45, ha="right")
    ax.set_yscale("log")
    ax.set_ylabel("horizontal RMSE against the truth [m]")
    ax.set_title(f"{data['name'].nunique()} flights / races")
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png", bbox_inches="tight")
    plt.close(fig)
    return True


def write_batch_report(out: str | Path, results: list[dict], wall_s: float, workers: str) -> Path:
    out = Path(out)
    summary = summary_frame(results)
    write_table(out / "batch_summary.csv", summary)
    errors = pd.DataFrame([{"name": r["name"], "error": r["error"]} for r in results if r.get("status") != "ok"],
                          columns=["name", "error"])
    write_table(out / "batch_errors.csv", errors)
    cons = consistency_frame(results)
    if len(cons):
        write_table(out / "batch_consistency.csv", cons)
    pct = _percentiles(summary)
    ok = sum(r.get("status") == "ok" for r in results)
    resumed = sum(bool(r.get("resumed")) for r in results)
    lines = ["# racepath batch", "",
             f"- {len(results)} tasks: {ok} ok ({resumed} already done, not run again), {len(errors)} failed",
             f"- wall time {wall_s:.1f} s on {workers}", ""]
    if len(errors):
        lines += ["## Failed", "", "| task | error |", "|---|---|"]
        lines += [f"| {e.name} | {str(e.error).replace('|', '/')} |" for e in errors.itertuples()]
        lines.append("")
    if len(pct):
        lines += ["## Monte Carlo: horizontal RMSE [m], 0.99 coverage, divergences", "",
                  pct.to_markdown(index=False, floatfmt=".3g"), ""]
    if len(cons):
        modes = ", ".join(f"{s}: {m}" for s, m in dict(zip(cons["scenario"], cons["sim_noise"], strict=True)).items())
        lines += ["## Consistency (99 % chi-square bands)", "",
                  f"Simulated sensors' errors (`sim_noise` per scenario; {modes}): `specs` = drawn from the sensor "
                  "specs the filters assume (a credibility test), `scenario` = the scenario's own (the filters' "
                  "mismatch with it is measured too).", "",
                  "ANEES: position NEES averaged over the races at each second, against chi2(3N)/N; "
                  "`anees_inside` is the fraction of seconds inside the band.", "",
                  cons[["scenario", "variant", "races", "anees_mean", "anees_band_lo", "anees_band_hi",
                        "anees_inside", "seconds"]].to_markdown(index=False, floatfmt=".3g"), "",
                  "The same apart: over the fault-free seconds (`clean`) and over the seconds inside an "
                  "unreliable-GPS window (`jammed`), each second's races of that kind against their own band "
                  "(`_inside`: the fraction of those seconds inside it). The NEES test is the `clean` one; a "
                  "filter without a GPS fault model (Filter 1, 2) is outside its model in a jam by design, so its "
                  "`jammed` figure measures the fault, not the covariance.", "",
                  cons[["scenario", "variant", "anees_clean", "anees_clean_inside", "anees_clean_seconds",
                        "anees_jammed", "anees_jammed_inside", "anees_jammed_seconds"]].to_markdown(
                      index=False, floatfmt=".3g"), "",
                  "NIS per degree of freedom over every sample of every race, [its 99 % band chi2(m n)/(m n)] "
                  "(filters; all columns in batch_consistency.csv). Below the band by design where R carries the "
                  "white equivalent of a correlated error (TAS: gusts; AHRS: the turn error; docs/estimation.md); "
                  "the AHRS quaternion's 4 components carry 3 dof (consistent: 0.75 per component).", "",
                  _nis_table(cons).to_markdown(index=False), ""]
    flights = summary[summary["kind"] == "flight"]
    if len(flights):
        lines += ["## Flights", "", flights.drop(columns=["kind", "scenario", "diverged"]).to_markdown(
            index=False, floatfmt=".3g"), ""]
    if _plot(out / "batch_rmse.png", summary):
        lines += ["![RMSE per variant](batch_rmse.png)", ""]
    path = out / "batch_report.md"
    write_text(path, "\n".join(lines) + "\n")
    return path
