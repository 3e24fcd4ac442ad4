"""racepath demo: the main job on the embedded default track.

Until the end-to-end stage lands (issue 8) this validates and summarises the
default track, the most complete stage that exists.
"""

from __future__ import annotations

from pipeline.commands import gates as gates_command
from pipeline.gates import default_track_path

HELP = "Run the main job on the embedded default track (gates.yaml)."


def add_arguments(parser):
    parser.add_argument("--out", default="out/demo", help="output folder")


def main(args) -> int:
    args.file = str(default_track_path())
    return gates_command.main(args)
