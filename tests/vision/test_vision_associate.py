"""Association of passages with the georeferenced course: order, laps, colour, heading, gaps."""

import numpy as np

from vision.associate import Candidate, associate
from vision.course import Course, make_gate


def _course(laps=2, turns=(None, None)):
    # a 4-gate oval: two blue gates heading north, a red and a blue heading south; ``turns``: the maneuvers
    # declared after B and D (the oval's two 180 deg turns)
    north, south = np.array([1.0, 0.0]), np.array([-1.0, 0.0])
    gates = {
        "A": make_gate("A", "blue", np.array([[0.0, -7.0], [0.0, 7.0]]), 25.0, north),
        "B": make_gate("B", "blue", np.array([[400.0, -7.0], [400.0, 7.0]]), 25.0, north, turns[0]),
        "C": make_gate("C", "red", np.array([[400.0, 293.0], [400.0, 307.0]]), 25.0, south),
        "D": make_gate("D", "blue", np.array([[0.0, 293.0], [0.0, 307.0]]), 25.0, south, turns[1]),
    }
    seq = tuple((lap, g) for lap in range(1, laps + 1) for g in "ABCD")
    return Course(gates, seq)


HEADING = {"A": 0.0, "B": 0.0, "C": np.pi, "D": np.pi}
COLOUR = {"A": "blue", "B": "blue", "C": "red", "D": "blue"}
TIMES = np.array([0.0, 4.5, 11.0, 15.5, 22.0, 26.5, 33.0, 37.5])  # ~90 m/s, turns in between


def _cands(slots, course, heading=True, gps=False, speed=np.nan):
    out = []
    for k in slots:
        lap, g = course.sequence[k]
        pos = course.gates[g].centre + 5.0 if gps else None
        out.append(Candidate(TIMES[k], COLOUR[g], HEADING[g] if heading else np.nan, pos, speed))
    return out


def test_every_passage_gets_its_gate_and_lap():
    course = _course()
    assert associate(_cands(range(8), course), course) == list(range(8))


def test_a_missed_gate_leaves_a_gap_and_is_not_invented():
    course = _course()
    slots = [0, 1, 3, 4, 5, 6, 7]  # C of lap 1 missed
    assert associate(_cands(slots, course), course) == slots


def test_colour_and_distance_flown_align_passages_around_a_missed_gate():
    """Without telemetry (no heading): B missed; the red passage pins the alignment and the distance flown
    from the first blue one to it (90 m/s x 11 s: the 700 m of A-B-C, not the 300 m of B-C) puts that one on A,
    with B left as a gap.  Without the speeds the video could as well start at B (nothing says where in the
    race it starts): B, C, D, no gate missed."""
    course = _course()
    slots = [0, 2, 3]  # A, C, D of lap 1
    assert associate(_cands(slots, course, heading=False, speed=90.0), course) == slots
    assert associate(_cands(slots, course, heading=False), course) == [1, 2, 3]


def test_a_video_without_telemetry_may_start_anywhere_on_the_course():
    """B, C, D of lap 1 at 90 m/s, no telemetry, the oval's turns declared: the first blue passage is B.  A (the
    first slot) would need the 700 m of A-B-C in 6.5 s (585 m at the measured speed: shorter than the course)
    and a missed B; the slots before the video's first passage are no missed gates (before, each cost one, the
    585 m were only checked against 120 m/s, and A won)."""
    course = _course(turns=("high_g_turn", "high_g_turn"))
    slots = [1, 2, 3]
    assert associate(_cands(slots, course, heading=False, speed=90.0), course) == slots


def test_a_false_candidate_between_gates_is_dropped():
    course = _course()
    cands = _cands(range(4), course)
    false = Candidate(2.0, "red", 0.0, None)  # a red detection heading north: no red gate heads north
    got = associate(cands[:1] + [false] + cands[1:], course)
    assert got == [0, -1, 1, 2, 3]


def test_never_two_passages_of_one_gate_in_one_lap():
    course = _course(laps=1)
    cands = _cands([0], course) + [Candidate(0.5, "blue", 0.0, None)]  # a second 'A' 45 m later
    got = associate(cands, course)
    assert sorted(s for s in got if s >= 0) == sorted(set(s for s in got if s >= 0))
    assert got.count(0) <= 1
    # 0.5 s after A, B (400 m away) is out of reach at 120 m/s: the duplicate is dropped
    assert got == [0, -1]


def test_gps_near_the_gate_helps_but_a_jammed_fix_cannot_veto():
    course = _course()
    cands = _cands(range(4), course, gps=True)
    jammed = Candidate(cands[1].time, "blue", 0.0, np.array([5000.0, 5000.0]))
    got = associate([cands[0], jammed, cands[2], cands[3]], course)
    assert got == [0, 1, 2, 3]


def test_no_candidates_gives_no_association():
    assert associate([], _course()) == []


def test_laps_are_told_apart_by_the_distance_flown_since_the_telemetry_started():
    course = _course()
    lap2 = [4, 5, 6, 7]  # only lap 2 in the video, telemetry from the start of the race
    cands = _cands(lap2, course, gps=True)  # GPS cannot tell laps apart: same gates, same places
    assert associate(cands, course, span=(TIMES[0] - 1.0, TIMES[-1] + 1.0)) == lap2
    lap1 = [0, 1, 2, 3]
    assert associate(_cands(lap1, course, gps=True), course, span=(TIMES[0] - 1.0, TIMES[-1] + 1.0)) == lap1


def test_a_passage_goes_to_the_gate_its_flight_time_reaches_not_the_nearer_one():
    """A, then (C missed) a blue passage 12.2 s later at 90 m/s: 1100 m flown is the straight course
    A-B-C-D, not the 400 m leg to B; the nearer gate would need the aircraft to fly 2.7x the leg."""
    course = _course(laps=1)
    cands = [Candidate(0.0, "blue", speed=90.0), Candidate(1100.0 / 90.0, "blue", speed=90.0)]
    assert associate(cands, course) == [0, 3]
    # without a speed there is nothing to tell them apart: the earliest slot wins
    assert associate([Candidate(0.0, "blue"), Candidate(1100.0 / 90.0, "blue")], course) == [0, 1]


def test_a_log_cut_around_one_passage_gives_its_gate_not_nothing():
    """The log starts and ends mid-course: gate C (700 m of course from the first gate) cannot be reached from
    the race's start in 1 s, nor the rest of the race flown in 1 s; those bounds assume the log covers the
    race, which this one contradicts.  C is C, in the earliest lap that fits."""
    course = _course()
    c = _cands([6], course, gps=True)  # lap 2's C
    assert associate(c, course, span=(TIMES[6] - 1.0, TIMES[6] + 1.0)) == [2]
    # a log started late in lap 1 (1 s before D) that ends after the race: D, flown south 1 s into the
    # log, contradicts a race start in the log (the first gate, A, is flown north), so only the end bound
    # is kept: D of lap 1, then lap 2
    slots = [3, 4, 5, 6, 7]
    assert associate(_cands(slots, course, gps=True), course, span=(TIMES[3] - 1.0, TIMES[7] + 1.0)) == slots


def test_a_looming_speed_faster_than_any_race_does_not_misplace_the_gates():
    """The default track's G3, G5, G7 (red, blue, red) without telemetry, fitted at 140 m/s (a fit without the
    AHRS heading trades heading rate against speed: 131-144 m/s measured at a true 90).  Taken at face value,
    the 6.6 s from G5 to G7 would be 920 m for a 600 m leg, and G7, G1 and G3 of the next lap fitted better;
    no race is flown faster than 120 m/s (AssociationParams.max_speed): G3, G5, G7."""
    from pipeline.io.track import default_track_path, load_track
    from pipeline.stages.vision import course_of_track

    course = course_of_track(load_track(default_track_path()))
    cands = [Candidate(t, c, speed=140.0) for t, c in ((12.12, "red"), (21.93, "blue"), (28.50, "red"))]
    assert [course.sequence[s] for s in associate(cands, course)] == [(1, "G3"), (1, "G5"), (1, "G7")]
