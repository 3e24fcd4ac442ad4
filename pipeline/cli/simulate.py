"""racepath simulate: a synthetic race with ground truth (race folder: docs/architecture.md)."""

from __future__ import annotations

from pipeline.io.atomic import check_output_folder
from pipeline.io.track import default_track_path, load_track

HELP = "Simulate a race with ground truth: telemetry, truth, gate passages (scenario: docs/scenario.md)."


def add_arguments(parser):
    parser.add_argument("--gates", default=str(default_track_path()), help="gates.yaml (default: the embedded track)")
    parser.add_argument("--out", required=True, help="output race folder")
    parser.add_argument("--seed", type=int, default=0, help="random seed (same seed, same race)")
    parser.add_argument("--scenario", default=None, help="scenario YAML (default: the built-in paper-like)")
    parser.add_argument("--laps", type=int, default=None, help="number of laps (default: the track's)")


def main(args) -> int:
    from pipeline.io.race_folder import write_race
    from pipeline.sim.race import simulate_race
    from pipeline.sim.scenario import load_scenario

    track = load_track(args.gates)
    scenario = load_scenario(args.scenario)
    check_output_folder(args.out)
    race = simulate_race(track, scenario, seed=args.seed, laps=args.laps)
    out = write_race(race, args.out)
    fig = race.meta["figures"]
    print(f"race    {out}  ({race.laps} laps, {race.meta['duration']:.1f} s, seed {race.seed}, {scenario.name})")
    print(
        f"flight  speed {fig['speed_min']:.1f}-{fig['speed_max']:.1f} m/s, max {fig['max_load_g']:.1f} g, "
        f"max roll rate {fig['max_roll_rate_deg_s']:.0f} deg/s, max altitude {fig['max_altitude']:.0f} m"
    )
    print(f"gates   {len(race.passages)} passages")
    for w in race.unreliable_gps:
        print(f"gps     unreliable {w['start']:.2f}-{w['end']:.2f} s")
    return 0
