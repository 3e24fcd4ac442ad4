"""Argument types and the parser class shared by every command."""

from __future__ import annotations

import argparse
import math
import re
import sys

from pipeline.errors import RacepathError


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line, like every other error of the CLI (exit 2)."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def finite_float(text: str) -> float:
    """A float option that must be a finite number (``nan``/``inf`` parse as floats but mean nothing here)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def parse_size(text: str) -> tuple[int, int]:
    """--size WIDTHxHEIGHT: even (4:2:0 video) and between 16x16 and 3840x2160."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m:
        raise RacepathError(f"--size: expected WIDTHxHEIGHT like 640x360, got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (16 <= w <= 3840 and 16 <= h <= 2160) or w % 2 or h % 2:
        raise RacepathError(f"--size: {w}x{h}: width and height must be even and between 16x16 and 3840x2160")
    return w, h
