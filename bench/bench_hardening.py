"""The fourteen failures of issue 16 ("Hardening"), reproduced against the CLI: what each gives now.

Each case runs ``python -m pipeline.cli ...`` as a user would (a fresh process, a time limit) and
prints its exit code, wall time and the last line it wrote to stderr.

    python bench/bench_hardening.py
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # this checkout, not an installed one

from tests.support import interrupts  # noqa: E402

FIX = ROOT / "tests" / "fixtures"
CLIP, GATES = FIX / "g1_g2.mp4", FIX / "race" / "gates.yaml"
BOMB = "[" + ", ".join(['&a0 ["lol"]'] + [f"&a{k} [{', '.join([f'*a{k - 1}'] * 9)}]" for k in range(1, 10)]) + "]"


def cli(*args, timeout=900.0, env=None):
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-m", "pipeline.cli", *map(str, args)], cwd=ROOT, capture_output=True,
                           text=True, timeout=timeout, env=env)
        lines = [x for x in p.stderr.splitlines() if x.strip() and not x.startswith(("video ", "filtering "))]
        return p.returncode, time.perf_counter() - t0, (lines[-1] if lines else p.stdout.strip().splitlines()[-1])
    except subprocess.TimeoutExpired:
        return None, time.perf_counter() - t0, f"still running after {timeout:.0f} s"


def gates_with(tmp: Path, key: str, text: str) -> Path:
    data = yaml.safe_load(GATES.read_text())
    data.pop(key, None)
    path = tmp / f"gates_{key}.yaml"
    path.write_text(f"{key}: {text}\n" + yaml.safe_dump(data, sort_keys=False))
    return path


def main() -> int:
    tmp = Path(tempfile.mkdtemp(prefix="bench-hardening-"))
    cli("simulate", "--out", tmp / "race", "--seed", "1")
    tel_full = tmp / "race" / "telemetry.csv"
    tel = interrupts.crop_telemetry(tmp / "race", tmp / "tel12.csv")
    rows = []

    def case(item, what, result):
        code, seconds, line = result
        rows.append((item, what, code, seconds, line))
        print(f"| {item} | {what} | {code} | {seconds:.1f} | {line} |", flush=True)

    print("| item | case | exit | s | last stderr line |\n|---|---|---|---|---|")
    for key in ("laps", "pylon_height", "order"):
        case(1, f"alias bomb in gates.yaml `{key}:`", cli("gates", gates_with(tmp, key, BOMB)))
    cmap = tmp / "bomb_map.yaml"
    cmap.write_text(f"columns:\n  time: {{column: {BOMB}}}\n")
    case(1, "alias bomb in a column map `column:`", cli("telemetry", tel, "--columns", cmap))
    case(2, "`laps: 1000000000`, racepath vision", cli("vision", "--video", CLIP, "--gates",
                                                        gates_with(tmp, "laps", "1000000000"), "--out", tmp / "v2"))
    # 3: SIGTERM once the filters run (two workers)
    out3 = tmp / "r3"
    t0 = time.perf_counter()
    proc = subprocess.Popen(interrupts.run_argv(tel, CLIP, out3, interrupts.VARIANTS_B), cwd=ROOT,
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, start_new_session=True)
    for line in proc.stderr:
        if "estimating" in line:
            time.sleep(0.5)
            proc.send_signal(signal.SIGTERM)
            break
    rest = proc.stderr.read().strip().splitlines()
    proc.wait()
    time.sleep(1.0)
    alive = subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True, text=True).stdout.split()
    staging = [p.name for p in out3.glob(".racepath-staging-*")] if out3.exists() else []
    case(3, "SIGTERM during `racepath run` (filters running)",
         (proc.returncode, time.perf_counter() - t0, f"{rest[-1] if rest else ''}; staging left: {len(staging)}, "
                                                     f"processes left: {len(alive)}"))
    # 4: a run with truth and a smoother, then one without into the same folder
    out4 = tmp / "r4"
    cli("run", "--telemetry", tel, "--video", CLIP, "--gates", GATES, "--out", out4, "--truth", tmp / "race",
        "--variants", "filter1", "smoother1")
    first = sorted(p.relative_to(out4).as_posix() for p in out4.rglob("*") if p.is_file())
    cli("run", "--telemetry", tel, "--video", CLIP, "--gates", GATES, "--out", out4, "--variants", "filter1")
    second = sorted(p.relative_to(out4).as_posix() for p in out4.rglob("*") if p.is_file())
    gone = sorted(set(first) - set(second))
    case(4, "re-run into the same folder (with truth + smoother, then neither)",
         (0, 0.0, f"{len(first)} files, then {len(second)}; removed: {', '.join(gone)}"))
    link = tmp / "links" / "clip.mp4"
    link.parent.mkdir()
    link.symlink_to(CLIP)
    r = cli("vision", "--video", link, "--gates", GATES, "--telemetry", tel_full, "--out", tmp / "v5")
    fixes = pd.read_csv(tmp / "v5" / "fixes.csv")
    report = json.loads((tmp / "v5" / "vision.json").read_text())
    case(5, "symlinked video, sidecar beside the real file",
         (r[0], r[1], f"offset {report['video_offset']} s from {report['video_offset_source']}; "
                      f"gates {list(fixes.gate_id)}"))
    case(6, "`--video-offset 1000` (run)", cli("run", "--telemetry", tel, "--video", CLIP, "--gates", GATES,
                                               "--out", tmp / "r6", "--video-offset", "1000"))
    shifted = pd.read_csv(tel)
    shifted["time"] += 10_000.0
    shifted.to_csv(tmp / "shifted.csv", index=False)
    case(6, "telemetry shifted by 10 000 s (vision)", cli("vision", "--video", CLIP, "--gates", GATES,
                                                          "--telemetry", tmp / "shifted.csv", "--out", tmp / "v6"))
    for value in ("nan", "inf"):
        case(7, f"`--video-offset {value}` (vision)", cli("vision", "--video", CLIP, "--gates", GATES, "--out",
                                                          tmp / "v7", f"--video-offset={value}"))
    ms = pd.read_csv(tel_full)
    ms["time"] *= 1000.0
    ms.to_csv(tmp / "ms.csv", index=False)
    case(8, "time column in ms read as s (run)", cli("run", "--telemetry", tmp / "ms.csv", "--video", CLIP,
                                                     "--gates", GATES, "--out", tmp / "r8"))
    (tmp / "latin1.yaml").write_bytes(GATES.read_bytes().replace(b"track: ", "track: caf\xe9 ".encode("latin-1")))
    case(9, "non-UTF-8 gates.yaml", cli("gates", tmp / "latin1.yaml"))
    (tmp / "cam.yaml").write_bytes(bytes(range(256)) * 8)
    case(9, "binary camera file", cli("vision", "--video", CLIP, "--gates", GATES, "--camera", tmp / "cam.yaml",
                                      "--out", tmp / "v9"))
    for name, content in (("binary", bytes(range(256)) * 8), ("abc", None)):
        d = tmp / f"side_{name}"
        d.mkdir()
        shutil.copy(CLIP, d / "clip.mp4")
        if content is None:
            side = json.loads(CLIP.with_suffix(".json").read_text())
            side["video_offset"] = "abc"
            content = json.dumps(side).encode()
        (d / "clip.json").write_bytes(content)
        case(9, f"sidecar: {name}", cli("vision", "--video", d / "clip.mp4", "--gates", GATES, "--out", d / "out"))
    (tmp / "afile").write_text("x")
    case(10, "vision --out <existing file>", cli("vision", "--video", CLIP, "--gates", GATES, "--out", tmp / "afile"))
    case(10, "render --out <existing file>/x.mp4", cli("render", "--race", tmp / "race", "--out",
                                                       tmp / "afile" / "x.mp4"))
    case(10, "run --out /proc/x", cli("run", "--telemetry", tel, "--video", CLIP, "--gates", GATES, "--out",
                                      "/proc/x"))
    gate = "  - {id: G%d, pylons: [{north: %d, east: 0}, {north: %d, east: 15}]}\n"
    for n in (100_000, 12_000):
        big = tmp / f"big{n}.yaml"
        big.write_text("origin: {lat: 1, lon: 2}\norder: [G0]\ngates:\n" + "".join(gate % (i, i, i) for i in range(n)))
        case(11, f"gates.yaml of {big.stat().st_size / 1e6:.1f} MB ({n} gates)", cli("gates", big))
    crop = pd.read_csv(tel_full)
    crop[(crop.time >= 2.0) & (crop.time <= 10.0)].to_csv(tmp / "crop.csv", index=False)
    r = cli("vision", "--video", CLIP, "--gates", GATES, "--telemetry", tmp / "crop.csv", "--out", tmp / "v12")
    n_fixes = len(pd.read_csv(tmp / "v12" / "fixes.csv"))
    case(12, "telemetry cropped to 2-10 s around G1, G2", (r[0], r[1], f"{r[2]} ({n_fixes} fixes)"))
    from vision.camera import Camera

    (tmp / "cam43.yaml").write_text(yaml.safe_dump(Camera.default((640, 480)).to_dict()))
    case(13, "4:3 calibration on the 16:9 clip", cli("vision", "--video", CLIP, "--gates", GATES, "--camera",
                                                     tmp / "cam43.yaml", "--out", tmp / "v13"))
    pd.read_csv(tel_full).iloc[:3].to_csv(tmp / "three.csv", index=False)
    case(14, "3-row log (run)", cli("run", "--telemetry", tmp / "three.csv", "--video", CLIP, "--gates", GATES,
                                    "--out", tmp / "r14"))
    for opt in ("skip_rows: -5", "comment: ''"):
        m = tmp / "m.yaml"
        m.write_text(f"csv: {{{opt}}}\ncolumns: {{time: time}}\n")
        case(14, f"column map `csv: {opt}`", cli("telemetry", tel, "--columns", m))
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
