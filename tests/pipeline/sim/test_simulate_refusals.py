"""What the simulator refuses, and the odd-but-valid tracks it flies (issue: bad input never a traceback)."""

from __future__ import annotations

import pytest

from pipeline.errors import RacepathError
from pipeline.io.track import default_track_path, load_track
from pipeline.sim.race import MAX_LOAD, simulate_race
from pipeline.sim.scenario import parse_scenario

ONE_GATE = """origin: {lat: 24.4539, lon: 54.3773, alt: 2.0}
order: [A]
gates:
  - id: A
    pylons: [{north: 0, east: -7}, {north: 0, east: 7}]
"""
BACK_AND_FORTH = ONE_GATE.replace("order: [A]", "order: [A, B]") + """  - id: B
    pylons: [{north: 500, east: -7}, {north: 500, east: 7}]
"""


def _track(tmp_path, text):
    path = tmp_path / "gates.yaml"
    path.write_text(text)
    return load_track(path)


@pytest.mark.parametrize("kwargs, message", [({"seed": -1}, "seed must be a whole number >= 0, got -1"),
                                             ({"laps": 100}, "laps must be a whole number from 1 to 50")])
def test_a_negative_seed_or_too_many_laps_is_refused(kwargs, message):
    """Before: ``simulate --seed -1`` was an internal ValueError; ``--laps 100`` simulated 100 laps although a
    track allows 50."""
    with pytest.raises(RacepathError, match=message):
        simulate_race(load_track(default_track_path()), **kwargs)


def test_the_builtin_scenario_flies_a_single_gate(tmp_path):
    """Before: the built-in scenario's jammed window (gates #5 to #8) refused any track of fewer than 8 gates
    ("'#5' is not a gate position"), a scenario the user never gave."""
    race = simulate_race(_track(tmp_path, ONE_GATE), seed=0, laps=1)
    assert len(race.passages) == 1 and race.unreliable_gps == []
    user = parse_scenario({"gps": {"windows": [{"from_gate": "#5", "to_gate": "#8", "lap": 1}]}})
    with pytest.raises(RacepathError, match="'#5' is not a gate position"):
        simulate_race(_track(tmp_path, ONE_GATE), user, seed=0, laps=1)  # a user's window still must fit


def test_a_track_no_airframe_can_fly_is_refused(tmp_path):
    """Before: two gates flown back and forth gave a race of 313 g and 17758 deg/s, written with rc 0 (its own
    telemetry then refused by `racepath telemetry` as an FLU logger)."""
    with pytest.raises(RacepathError, match=rf"simulated path pulls \d+ g at t = .* beyond the {MAX_LOAD:g} g"):
        simulate_race(_track(tmp_path, BACK_AND_FORTH), parse_scenario({"gps": {"windows": []}}), seed=0, laps=2)
