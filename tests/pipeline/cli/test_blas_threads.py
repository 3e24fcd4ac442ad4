"""The CLI runs one BLAS thread per process unless the user says otherwise (pipeline/cli/__init__.py)."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
# prints the BLAS setting at the moment numpy is first imported (a meta-path hook sees the import), then after
PROBE = """
import os, sys
class _Watch:
    def find_spec(self, name, path=None, target=None):
        if name == "numpy" and not hasattr(self, "seen"):
            self.seen = os.environ.get("OPENBLAS_NUM_THREADS")
        return None
w = _Watch()
sys.meta_path.insert(0, w)
import pipeline.cli
pipeline.cli._load_commands()  # the command modules import numpy, as `racepath` does before any command runs
print(getattr(w, "seen", "numpy not imported"), os.environ.get("OPENBLAS_NUM_THREADS"))
"""


def _probe(**env) -> str:
    base = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env={**base, **env}, capture_output=True,
                         text=True, check=True)
    return out.stdout.strip()


def test_the_cli_sets_one_blas_thread_before_numpy_loads_and_keeps_the_users_choice():
    assert _probe() == "1 1"  # already 1 when numpy first loads, not only afterwards
    assert _probe(OPENBLAS_NUM_THREADS="4") == "4 4"
