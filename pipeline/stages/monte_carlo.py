"""One simulated race of a Monte Carlo study: simulate, draw camera fixes from the truth, run, score.

No rendering: the fixes are the true CG crossings of the gate lines with the errors of the
vision stage as measured on rendered video (docs/vision.md: passage-time RMS 0.84-1.02 ms;
the lateral position from the pylon bearings, 1 deg at ~30 m range = 0.5 m), and the same
sigmas given to the filters, so the study tests the estimators, not the detector.
Returned: per variant the truth metrics, the position NEES on a 1 Hz grid (for the average
NEES over races) with each grid second's flag "inside an unreliable-GPS window" (``nees_jammed``: the
report's ANEES over the fault-free and the jammed seconds apart, docs/estimation.md, "Monte Carlo
credibility"), each sensor's mean NIS with its dimension, and divergence flags.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.io.fixes import FIX_COLUMNS
from pipeline.io.telemetry import telemetry_from_frame
from pipeline.stages.results import VisionOutput

SIGMA_TIME = 1.0e-3  # s, passage time (vision, rendered clips)
SIGMA_LATERAL = 0.5  # m, along the gate line
NEES_RATE = 1.0  # Hz: the grid NEES is returned on (races are averaged per grid time)


def fixes_from_truth(race, rng: np.random.Generator) -> pd.DataFrame:
    """Camera fixes at the true passages, perturbed by the vision's error model."""
    p = race.passages
    track = race.track
    rows = []
    velocity = race.trajectory.velocity(p["time"].to_numpy(float))[:, :2]
    for (_, r), vel in zip(p.iterrows(), velocity, strict=True):
        gid = str(r["gate_id"])
        n = track.normal(gid)
        v = abs(float(vel @ n))  # closing speed along the gate normal
        right = np.array([-n[1], n[0]])
        dt, dl = rng.normal(0.0, SIGMA_TIME), rng.normal(0.0, SIGMA_LATERAL)
        lateral = float(r["lateral"]) + dl
        point = track.gate(gid).centre[:2] + lateral * right
        cov = (v * SIGMA_TIME) ** 2 * np.outer(n, n) + SIGMA_LATERAL**2 * np.outer(right, right)
        rows.append({"time": float(r["time"]) + dt, "gate_id": gid, "lap": int(r["lap"]), "north": point[0],
                     "east": point[1], "cov_nn": cov[0, 0], "cov_ne": cov[0, 1], "cov_ee": cov[1, 1],
                     "frame_first": -1, "frame_last": -1, "confidence": 1.0, "lateral_offset": lateral,
                     "sigma_time": SIGMA_TIME, "speed": float(v)})
    return pd.DataFrame(rows, columns=list(FIX_COLUMNS)).astype(FIX_COLUMNS)


def _diverged(est) -> bool:
    if not (np.all(np.isfinite(est.x)) and np.all(np.isfinite(est.P_pos))):
        return True
    return bool(np.any(np.linalg.eigvalsh(0.5 * (est.P_pos + np.swapaxes(est.P_pos, 1, 2)))[:, 0] <= 0))


def consistency(est, truth_time, truth_ned, grid) -> dict:
    """Position NEES on ``grid`` (3 dof), mean NIS and sample count per sensor, divergence."""
    pos = est.position_at(grid)
    err = pos - np.stack([np.interp(grid, truth_time, truth_ned[:, i]) for i in range(3)], axis=1)
    P = est.P_pos_at(grid)
    nees = np.einsum("ki,ki->k", err, np.linalg.solve(P, err[..., None])[..., 0])
    nis = {}
    for name, inn in est.innovations.items():
        if len(inn.time):
            q = np.einsum("ki,ki->k", inn.nu, np.linalg.solve(inn.S, inn.nu[..., None])[..., 0])
            nis[name] = {"mean": float(np.mean(q)), "n": int(len(q)), "dof": int(inn.nu.shape[1])}
    return {"nees": nees.tolist(), "nis": nis, "diverged": _diverged(est)}


def run_race(out, track, scenario, seed: int, laps, variants, specs, use_fixes: bool, sim_noise="specs") -> dict:
    """The race's metrics (module docstring); its run folder (tables, report, no .rrd) in ``out``.

    ``sim_noise`` "specs": the simulated sensors err as ``specs`` say (pipeline.sim.spec_noise, per-race
    constants from the seed); "scenario": as ``scenario`` says.
    """
    from pipeline.sim.race import simulate_race
    from pipeline.sim.scenario import Scenario
    from pipeline.stages import job
    from pipeline.stages.evaluate import in_windows

    if sim_noise == "specs":
        from pipeline.sim.spec_noise import scenario_from_specs

        scenario = scenario_from_specs(specs, scenario or Scenario(), np.random.default_rng([seed, 13]))
    race = simulate_race(track, scenario, seed=seed, laps=laps)
    tel = telemetry_from_frame(race.telemetry, race.track, source=f"simulated race seed {seed}")
    rng = np.random.default_rng([seed, 7])
    fixes = fixes_from_truth(race, rng) if use_fixes else pd.DataFrame(columns=list(FIX_COLUMNS)).astype(FIX_COLUMNS)
    truth = job.truth_from_race(race)
    bearings = None
    if use_fixes:  # the vision's per-frame pylon bearings, drawn from the truth too (pipeline.sim.bearings)
        from pipeline.sim.bearings import bearings_from_truth

        bearings = bearings_from_truth(race, np.random.default_rng([seed, 11]))
    vision = VisionOutput(fixes=fixes, bearings=bearings, bearings_white=False)  # drawn white
    result = job.run_job(out, race.track, tel, vision, truth=truth, variants=variants,
                         specs=specs, jobs=1, notes=[f"Monte Carlo race, seed {seed}"], record=False)
    grid = np.arange(np.ceil(truth.time[0]), truth.time[-1], 1.0 / NEES_RATE)
    summary = result.evaluation.truth_summary.set_index("variant")
    per_variant = {}
    for key, est in result.estimates.items():
        row = summary.loc[key].to_dict()
        g = grid[(grid >= est.time[0]) & (grid <= est.time[-1])]
        row.update(consistency(est, truth.time, truth.ned, g))
        row["nees_jammed"] = in_windows(g, truth.windows).tolist()
        row["runtime_s"] = float(est.runtime_s)
        per_variant[key] = row
    return {"variants": per_variant, "duration": float(truth.time[-1] - truth.time[0])}
