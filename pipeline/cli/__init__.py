"""The ``racepath`` command line: one sub-command per module of this package.

Each command module exposes ``HELP`` (one line), ``add_arguments(parser)`` and
``main(args) -> int``.  Bad input raises RacepathError and becomes one line on
stderr with a non-zero exit code; set RACEPATH_DEBUG=1 to see the traceback.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys

from pipeline.cli.args import OneLineParser
from pipeline.errors import RacepathError
from pipeline.stages.interrupt import Interrupted, interruptible

COMMANDS = ("demo", "run", "batch", "simulate", "render", "vision", "gates", "telemetry")


def _load_commands():
    return {name: importlib.import_module(f"pipeline.cli.{name}") for name in COMMANDS}


def build_parser() -> OneLineParser:
    parser = OneLineParser(
        prog="racepath",
        description="Reconstruct a race airplane's flight path from telemetry and cockpit video.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name, module in _load_commands().items():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    command = "racepath"
    try:
        with interruptible():  # SIGINT/SIGTERM: workers killed, temporary files removed, one line
            parser = build_parser()
            args = parser.parse_args(argv)
            if not getattr(args, "_main", None):
                parser.print_help()
                return 2
            command = f"racepath {args.command}"
            return int(args._main(args) or 0)
    except RacepathError as exc:
        print(f"{command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.: not an error of ours
        sys.stderr.close()
        return 0
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        print(f"{command}: interrupted ({signal.Signals(signum).name}); nothing half-written", file=sys.stderr)
        return 128 + signum
    except Exception as exc:  # noqa: BLE001 - the CLI never shows a traceback unless asked
        if os.environ.get("RACEPATH_DEBUG"):
            raise
        text = str(exc).replace("\n", "\\n")
        print(f"{command}: internal error: {type(exc).__name__}: {text}", file=sys.stderr)
        return 1
