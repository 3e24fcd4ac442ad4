"""The CLI runs one BLAS thread per process unless the user says otherwise (pipeline/cli/__init__.py)."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
PROBE = "import pipeline.cli, os; print(os.environ.get('OPENBLAS_NUM_THREADS'))"


def _probe(**env) -> str:
    base = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env={**base, **env}, capture_output=True,
                         text=True, check=True)
    return out.stdout.strip()


def test_the_cli_sets_one_blas_thread_before_numpy_loads_and_keeps_the_users_choice():
    assert _probe() == "1"
    assert _probe(OPENBLAS_NUM_THREADS="4") == "4"
