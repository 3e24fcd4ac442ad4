"""The layer rules, checked by parsing every import of the product packages.

estimation (numpy, scipy, numba) <- vision (+ OpenCV, PyAV) <- pipeline (everything).
Only the recording stage talks to Rerun, and nothing outside the CLI imports the CLI.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("estimation", "vision", "pipeline")
ALLOWED_THIRD_PARTY = {
    "estimation": {"numpy", "scipy", "numba", "gtsam"},
    "vision": {"numpy", "scipy", "numba", "cv2", "av"},
}
RERUN_USERS = {"pipeline/stages/record.py", "pipeline/stages/record_views.py"}


def imports_of(source: str) -> set[str]:
    """Top-level dotted names imported by ``source`` (absolute imports; relative ones are refused)."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                names.add("." * node.level + (node.module or ""))
            else:
                names.add(node.module)
                if node.module == "pipeline":  # from pipeline import cli
                    names.update(f"pipeline.{a.name}" for a in node.names)
    return names


def violations(rel: str, source: str) -> list[str]:
    """The layer rules broken by one module at path ``rel`` (relative to the repository)."""
    layer = rel.split("/")[0]
    found = []
    for name in sorted(imports_of(source)):
        top = name.split(".")[0]
        if name.startswith("."):
            found.append(f"{rel}: relative import {name}")
        elif layer in ALLOWED_THIRD_PARTY:
            stdlib = top in sys.stdlib_module_names or top == "__future__"
            mine = top == layer or (layer == "vision" and top == "estimation")
            if not (stdlib or mine or top in ALLOWED_THIRD_PARTY[layer]):
                found.append(f"{rel}: {layer} imports {name}")
        if top == "rerun" and rel not in RERUN_USERS:
            found.append(f"{rel}: imports rerun (only {', '.join(sorted(RERUN_USERS))} may)")
        if (name == "pipeline.cli" or name.startswith("pipeline.cli.")) and not rel.startswith("pipeline/cli/"):
            found.append(f"{rel}: imports the CLI ({name})")
    return found


def product_modules():
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            yield path.relative_to(ROOT).as_posix(), path.read_text()


def test_every_product_module_keeps_the_layer_rules():
    modules = list(product_modules())
    assert len(modules) > 60  # the walk found the packages
    broken = [v for rel, src in modules for v in violations(rel, src)]
    assert broken == []


@pytest.mark.parametrize(
    ("rel", "line"),
    [
        ("estimation/ukf.py", "import pandas as pd"),
        ("estimation/ukf.py", "from vision.camera import Camera"),
        ("estimation/ukf.py", "import cv2"),
        ("vision/detect.py", "from pipeline.io.track import Track"),
        ("vision/detect.py", "import rerun as rr"),
        ("pipeline/stages/report.py", "import rerun as rr"),
        ("pipeline/stages/job.py", "from pipeline.cli.run import print_summary"),
        ("pipeline/sim/fixtures.py", "from pipeline.cli import main"),
        ("vision/stage.py", "from .detect import Blob"),
        ("pipeline/stages/demo.py", "from pipeline import cli"),
    ],
)
def test_a_forbidden_import_added_to_a_real_module_is_caught(rel, line):
    source = (ROOT / rel).read_text()
    assert violations(rel, source) == []
    broken = violations(rel, source + "\n" + line + "\n")
    assert broken and all(b.startswith(rel) for b in broken)


@pytest.mark.parametrize(
    ("rel", "line"),
    [
        ("estimation/ukf.py", "import numba"),
        ("vision/detect.py", "from estimation.model import quaternion_to_euler"),
        ("pipeline/stages/record.py", "import rerun.blueprint as rrb"),
        ("pipeline/cli/demo.py", "from pipeline.cli.run import print_summary"),
    ],
)
def test_allowed_imports_pass(rel, line):
    assert violations(rel, (ROOT / rel).read_text() + "\n" + line + "\n") == []
