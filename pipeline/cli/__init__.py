"""The ``racepath`` command line: one sub-command per module of this package.

Each command module exposes ``HELP`` (one line), ``add_arguments(parser)`` and
``main(args) -> int``.  Bad input raises RacepathError and becomes one line on
stderr with a non-zero exit code; set RACEPATH_DEBUG=1 to see the traceback.
"""

from __future__ import annotations

import os

# One BLAS thread per process, set before numpy loads: racepath parallelises over processes (filter runs,
# Dask tasks), and OpenBLAS's own threads competing with them on a loaded 2-core machine took a 5715 x 29
# banded Cholesky of Smoother 4 from 8 ms to 5.4 s.  The user's own setting wins.
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import importlib  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402

from pipeline.cli.args import OneLineParser  # noqa: E402
from pipeline.errors import RacepathError  # noqa: E402
from pipeline.stages.interrupt import Interrupted, interruptible  # noqa: E402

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
