"""Pixel noise of the per-frame pylon bearings, measured on rendered clips against the projected truth.

For each clip (a folder with clip.mp4 + clip.json sidecar pointing at its race folder): the vision stage
(telemetry-guided, as `racepath run` runs it) emits the bearings table; each row's rays are compared with
the rays from the simulator's true pose (truth_highrate, 500 Hz, at the row's time) to the same pylon
points.  The error of each end, in the chart about the measured ray, is split across / along the pylon's
image axis and converted to pixels with the lens' local scale.  Prints per clip: rows, the robust sigma
(1.4826 MAD) and RMS of each component [px], its frame-to-frame variance factor g (``white_factor``), the
across-axis correlation of the two ends, the share of rows beyond 5 sigma (of the model), and the vision
stage's time.

    nice -n 10 python bench/bench_bearing_noise.py /work/vclips/clips/solid-noon-pinhole [...]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout, not an installed one

from estimation import model  # noqa: E402
from estimation.bearing import ray_basis
from pipeline.io.camera_file import camera_for_video
from pipeline.io.race_folder import load_race
from pipeline.io.telemetry import load_telemetry
from pipeline.stages import bearings as bstage
from pipeline.stages.vision import run_vision_stage
from vision.bearings import pixel_scales


def true_rays(table: pd.DataFrame, truth: pd.DataFrame) -> list[np.ndarray]:
    t = table["time"].to_numpy(float)
    x = np.stack([np.interp(t, truth["time"], truth[c]) for c in model.STATE_NAMES[:10]], axis=1)
    x[:, model.QUAT] /= np.linalg.norm(x[:, model.QUAT], axis=1, keepdims=True)
    R = model.rotation_body_to_ned(x[:, model.QUAT])
    lever = table[["lever_x", "lever_y", "lever_z"]].to_numpy(float)
    out = []
    for cols in (["north", "east", "base_down"], ["top_north", "top_east", "top_down"]):
        p = table[cols].to_numpy(float)
        body = np.einsum("nji,nj->ni", R, p - x[:, model.POS]) - lever
        out.append(body / np.linalg.norm(body, axis=1, keepdims=True))
    return out


def errors_px(table: pd.DataFrame, truth: pd.DataFrame, camera) -> dict[str, np.ndarray]:
    """Per row: across / along errors of base and top [px] (true minus measured, in the chart); the rays'
    points are the table's (an unresolved tip's middle where vision.bearings models it so)."""
    meas = [table[c].to_numpy(float) for c in (["base_x", "base_y", "base_z"], ["top_x", "top_y", "top_z"])]
    true = true_rays(table, truth)
    axis3 = meas[1] - meas[0]
    rot = np.asarray(camera.rotation, dtype=float)  # camera -> body
    k = pixel_scales(camera, meas[0] @ rot, meas[1] @ rot)  # (n, end, across / along) [rad / px]
    out = {}
    for i, (end, (b0, tr)) in enumerate(zip(("base", "top"), zip(meas, true, strict=True), strict=True)):
        B = ray_basis(b0)
        d = np.einsum("nij,nj->ni", B, tr)
        chart = d[:, :2] / d[:, 2:3]
        a = axis3 - np.sum(axis3 * b0, axis=1, keepdims=True) * b0
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        c = np.cross(b0, a)
        ac = np.einsum("nij,nj->ni", B[:, :2], a)
        cc = np.einsum("nij,nj->ni", B[:, :2], c)
        out[f"cross_{end}"] = np.sum(chart * cc, axis=1) / k[:, i, 0]
        out[f"along_{end}"] = np.sum(chart * ac, axis=1) / k[:, i, 1]
    return out


def robust(v):
    return 1.4826 * float(np.median(np.abs(v - np.median(v))))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clips", nargs="+", type=Path)
    ap.add_argument("--save", type=Path, default=None, help="folder for each clip's bearings + errors CSV")
    args = ap.parse_args()
    rows, pooled = [], []
    for clip in args.clips:
        side = json.loads((clip / "clip.json").read_text())
        race = load_race(side["race"])
        tel = load_telemetry(race.telemetry_path, race.track)
        t0 = time.perf_counter()
        vis = run_vision_stage(clip / "clip.mp4", race.track, tel, float(side["video_offset"]))
        dt = time.perf_counter() - t0
        raw = vis.bearings
        truth = pd.read_parquet(Path(side["race"]) / "truth_highrate.parquet")
        # what the filters see: each end carried from its row time with the telemetry's gyro (rolling shutter)
        table = raw.copy()
        gyro = (tel.imu.time, tel.imu.values[:, 3:6])
        for end in ("base", "top"):
            cols = [f"{end}_x", f"{end}_y", f"{end}_z"]
            table[cols] = bstage.rolling_shutter(raw[cols].to_numpy(float), raw[f"dt_{end}"].to_numpy(float),
                                                 raw["time"].to_numpy(float), gyro)
        camera = camera_for_video(clip / "clip.mp4")
        e = errors_px(table, truth, camera)
        e_raw = errors_px(raw, truth, camera)
        if args.save:
            args.save.mkdir(parents=True, exist_ok=True)
            pd.concat([table, pd.DataFrame(e)], axis=1).to_csv(args.save / f"{clip.name}.csv", index=False)
        r = {"clip": clip.name, "rows": len(table), "fixes": len(vis.fixes), "vision_s": round(dt, 1)}
        for k, v in e.items():
            r[f"{k}_med"] = round(float(np.median(v)), 2)
            r[f"{k}_sig"] = round(robust(v), 2)
            r[f"{k}_rms"] = round(float(np.sqrt(np.mean(v**2))), 2)
        cross_raw = np.r_[e_raw["cross_base"], e_raw["cross_top"]]
        r["cross_rms_uncorrected"] = round(float(np.sqrt(np.mean(cross_raw**2))), 2)
        for k, v in e.items():  # frame-to-frame correlation of each component (white equivalent g)
            r[f"{k}_g"] = round(bstage.white_factor(table, v, 5 * (bstage.SIGMA_CROSS_PX if k.startswith("cross")
                                                             else bstage.SIGMA_ALONG_PX)), 1)
        rho = np.corrcoef(e["cross_base"], e["cross_top"])[0, 1] if len(table) > 2 else np.nan
        r["rho_cross"] = round(float(rho), 2)
        sc, sa = 5 * bstage.SIGMA_CROSS_PX, 5 * bstage.SIGMA_ALONG_PX
        beyond = ((np.abs(e["cross_base"]) > sc) | (np.abs(e["cross_top"]) > sc)
                  | (np.abs(e["along_base"]) > sa) | (np.abs(e["along_top"]) > sa))
        r["beyond_5sigma"] = round(float(np.mean(beyond)), 3) if len(table) else np.nan
        rows.append(r)
        pooled.append((table.assign(gate_id=clip.name + table["gate_id"].astype(str)), e))
        print(pd.DataFrame([r]).to_string(index=False), flush=True)
    print(pd.DataFrame(rows).to_string(index=False))
    # pooled over the clips: rms and white equivalent sqrt(g) rms of each component (rows within 5 sigma)
    table = pd.concat([p[0] for p in pooled], ignore_index=True)
    for k in pooled[0][1]:
        v = np.concatenate([p[1][k] for p in pooled])
        clip_px = 5 * (bstage.SIGMA_CROSS_PX if k.startswith("cross") else bstage.SIGMA_ALONG_PX)
        rms = float(np.sqrt(np.mean(v[np.abs(v) < clip_px] ** 2)))
        g = bstage.white_factor(table, v, clip_px)
        print(f"pooled {k}: rms {rms:.2f} px, g {g:.1f}, white equivalent {np.sqrt(g) * rms:.2f} px")


if __name__ == "__main__":
    main()
