"""racepath gates FILE: validate a track and print its summary."""

from __future__ import annotations

import numpy as np

from pipeline.io.track import default_track_path, load_track

HELP = "Validate a gates.yaml track and print a summary of its gates in local NED."


def add_arguments(parser):
    parser.add_argument(
        "file", nargs="?", default=str(default_track_path()), help="gates.yaml (default: the embedded track)"
    )


def main(args) -> int:
    track = load_track(args.file)
    print(f"track   {track.name}")
    print(f"origin  lat {track.origin.lat:.6f}  lon {track.origin.lon:.6f}  alt {track.origin.alt:.1f} m")
    print(f"laps    {track.laps}, order {' '.join(track.order)}")
    print(f"{'gate':>6} {'north':>9} {'east':>9} {'width':>6} {'height':>6} {'heading':>8}  colour  maneuver")
    length = 0.0
    centres = [track.gate(g).centre for g in track.order]
    for a, b in zip(centres, centres[1:] + centres[:1], strict=True):
        length += float(np.linalg.norm(b[:2] - a[:2]))
    for gid in track.order:
        g = track.gate(gid)
        n = track.normal(gid)
        heading = round(float(np.degrees(np.arctan2(n[1], n[0]))), 1) % 360.0
        print(
            f"{gid:>6} {g.centre[0]:9.1f} {g.centre[1]:9.1f} {g.width:6.1f} {g.height:6.1f} {heading:8.1f}  "
            f"{g.colour:<7} {g.maneuver_after or '-'}"
        )
    print(f"gate-to-gate lap length {length:.0f} m (straight lines; the flown path is longer)")
    return 0
