"""Interrupt a real ``racepath run`` at a chosen moment and classify what its folder holds afterwards.

Used by tests/pipeline/stages/test_job_signals.py (a few random points) and bench/bench_signals.py (many).
Run A publishes a first result set; run B (other variants: another set of files) is started in its own
process group, signalled after ``delay`` seconds, and must leave either A's set byte for byte or B's set
complete (its manifest, every listed file, no stale file of A, no hidden file), and no process behind.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures"
VARIANTS_A = ["filter1", "smoother1"]  # one filter run: no pool
VARIANTS_B = ["filter1", "filter3"]  # two filter runs: two worker processes with --jobs 2


def crop_telemetry(race: Path, out: Path, end: float = 12.0) -> Path:
    """The first ``end`` seconds of a race's telemetry (G1 and G2 of the g1_g2 clip): a short run."""
    tel = pd.read_csv(race / "telemetry.csv")
    tel[tel["time"] <= end].to_csv(out, index=False)
    return out


def tiny_clip(path: Path) -> Path:
    """A 2 s clip of 64x48 grey frames: the vision stage takes no time (it finds no gate)."""
    from tests.support.synthetic import write_clip

    write_clip(path, n_frames=20, size=(64, 48), fps=10)
    return path


def run_argv(telemetry: Path, video: Path, out: Path, variants: list[str]) -> list[str]:
    return [sys.executable, "-m", "pipeline.cli", "run", "--telemetry", str(telemetry), "--video", str(video),
            "--gates", str(FIXTURES / "race" / "gates.yaml"), "--out", str(out), "--jobs", "2", "--video-offset", "0",
            "--variants", *variants]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@dataclass
class Outcome:
    delay: float
    signum: int
    returncode: int
    state: str  # "previous" | "new" | "mixed: ..."
    leftover_processes: bool
    seconds: float


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def classify(folder: Path, before: dict[str, bytes], new_names: set[str]) -> str:
    now = snapshot(folder)
    if now == before:
        return "previous"
    hidden = [n for n in now if any(part.startswith(".") for part in n.split("/"))]
    if hidden:
        return f"mixed: hidden files {hidden}"
    if set(now) != new_names:
        return f"mixed: files {sorted(set(now) ^ new_names)} differ from the new set"
    listed = set(now["manifest.txt"].decode().split())
    if listed | {"manifest.txt"} != set(now):
        return "mixed: the manifest does not list the folder"
    same = [n for n in now if n in before and now[n] == before[n] and n.endswith((".md", ".csv"))]
    if same and "report.md" in same:
        return "mixed: the new set holds the previous report"
    return "new"


def interrupt_run(telemetry: Path, video: Path, previous: Path, work: Path, new_names: set[str], delay: float,
                  signum: int, timeout: float = 300.0) -> Outcome:
    """Copy ``previous`` (a folder holding run A) to ``work``, start run B there, signal it after ``delay``."""
    shutil.rmtree(work, ignore_errors=True)
    shutil.copytree(previous, work)
    before = snapshot(work)
    t0 = time.perf_counter()
    proc = subprocess.Popen(run_argv(telemetry, video, work, VARIANTS_B), cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        proc.send_signal(signum)
    code = proc.wait(timeout=timeout)
    seconds = time.perf_counter() - t0
    deadline = time.perf_counter() + 5.0  # SIGKILLed workers are reaped by the parent before it exits
    while _group_alive(proc.pid) and time.perf_counter() < deadline:
        time.sleep(0.05)
    leftover = _group_alive(proc.pid)
    if leftover:
        os.killpg(proc.pid, signal.SIGKILL)  # never leave them to the next test
    return Outcome(delay, signum, code, classify(work, before, new_names), leftover, seconds)
