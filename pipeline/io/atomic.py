"""Atomic output: write to a temporary file in the target folder, then rename.

A crash or a bad input never leaves a half-written file behind, and re-running
into the same folder replaces each output in one step.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pandas as pd

from pipeline.errors import RacepathError

UMASK = os.umask(0o022)
os.umask(UMASK)  # read the process umask once: mkstemp creates 0600 files, outputs get the usual mode


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    os.chmod(tmp, 0o666 & ~UMASK)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_table(path: str | Path, frame: pd.DataFrame) -> None:
    """Write a DataFrame as CSV or Parquet (chosen by the suffix), atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        if path.suffix == ".parquet":
            frame.to_parquet(tmp, index=False)
        elif path.suffix == ".csv":
            frame.to_csv(tmp, index=False, float_format="%.9g")
        else:
            raise ValueError(f"{path}: unsupported table format (use .csv or .parquet)")


def check_output_folder(path: str | Path, option: str = "--out", _named: Path | None = None) -> Path:
    """Fail before any work if ``path`` cannot become a folder we write into; creates nothing.

    The nearest existing folder on the way must accept a new entry: probed by creating and removing a
    temporary folder in it (permissions, read-only and pseudo file systems such as /proc all answer)."""
    path = Path(path)
    named = _named or path  # the path the user gave, for the message
    if path.exists() and not path.is_dir():
        raise RacepathError(f"{option} {named}: {path} exists and is not a folder")
    existing = next(p for p in (path, *path.absolute().parents) if p.exists())
    if not existing.is_dir():
        raise RacepathError(f"{option} {named}: {existing} is a file, not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".racepath-probe-", dir=existing))
    except OSError as exc:
        raise RacepathError(f"{option} {named}: cannot write in {existing}: {exc.strerror}") from None
    return path


def check_output_file(path: str | Path, option: str = "--out") -> Path:
    """Fail before any work if ``path`` cannot be written as a file (see check_output_folder)."""
    path = Path(path)
    if path.is_dir():
        raise RacepathError(f"{option} {path}: is a folder, expected a file name")
    check_output_folder(path.parent, option, _named=path)
    return path
