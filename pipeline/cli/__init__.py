"""The ``racepath`` command line: one sub-command per module of this package.

Each command module exposes ``HELP`` (one line), ``add_arguments(parser)`` and
``main(args) -> int``.  Bad input raises RacepathError and becomes one line on
stderr with a non-zero exit code; set RACEPATH_DEBUG=1 to see the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from pipeline.errors import RacepathError

COMMANDS = ("demo", "run", "batch", "simulate", "render", "vision", "gates", "telemetry")


def _load_commands():
    return {name: importlib.import_module(f"pipeline.cli.{name}") for name in COMMANDS}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="racepath",
        description="Reconstruct a race airplane's flight path from telemetry and cockpit video.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in _load_commands().items():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_main", None):
        parser.print_help()
        return 2
    try:
        return int(args._main(args) or 0)
    except RacepathError as exc:
        print(f"racepath {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.: not an error of ours
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print(f"racepath {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the CLI never shows a traceback unless asked
        if os.environ.get("RACEPATH_DEBUG"):
            raise
        print(f"racepath {args.command}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1

