"""gates.yaml `pylon`: the pylons' design as data (shape, base and top width, fabric, bands); the default
covers the solid and the banded designs; every bad key is one clear error naming file, place and key."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from pipeline.errors import RacepathError
from pipeline.io.track import default_track_path, load_track
from pipeline.stages.vision import course_of_track
from vision.course import PylonDesign
from vision.params import DetectorParams
from vision.stage import _design_leans, design_reach

DEFAULT = yaml.safe_load(default_track_path().read_text())
AIR_GATE = {"shape": "asymmetric", "base_width": 5.0, "top_width": 1.0, "fabric": "colour",
            "bands": [[0.222, 0.333], [0.667, 0.778]]}


def _load(tmp_path, edit):
    data = copy.deepcopy(DEFAULT)
    edit(data)
    path = tmp_path / "gates.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_track(path)


def test_without_a_design_every_gate_has_the_default_and_vision_measures_the_lean():
    track = load_track(default_track_path())
    assert all(g.design == PylonDesign() and not g.design.given for g in track.gates.values())
    course = course_of_track(track)
    assert set(_design_leans(course).values()) == {None}
    assert design_reach(course, DetectorParams()) == DetectorParams()  # the walk's default reach (f = 1/4)


def test_a_track_design_applies_to_every_gate_and_a_gate_may_override_it(tmp_path):
    def edit(d):
        d["pylon"] = AIR_GATE
        d["gates"][0]["pylon"] = {"shape": "symmetric", "fabric": "white", "bands": [[0.667, 1.0]]}

    track = _load(tmp_path, edit)
    first, *rest = [track.gates[g["id"]].design for g in DEFAULT["gates"]]
    assert all(d.shape == "asymmetric" and d.given and d.bands == ((0.222, 0.333), (0.667, 0.778)) for d in rest)
    assert first.shape == "symmetric" and first.fabric == "white" and first.base_width == 5.0  # the rest inherited
    g = rest[0]
    assert g.lean(25.0) == pytest.approx(2.0 / 25.0) and first.lean(25.0) == 0.0
    assert g.coloured_fraction() == pytest.approx(0.667 - 0.333) and first.coloured_fraction() == pytest.approx(0.333)
    course = course_of_track(track)
    leans = _design_leans(course)
    colour0 = course.gates[DEFAULT["gates"][0]["id"]].colour
    assert leans[colour0] is None  # its colour's gates disagree: measured
    assert design_reach(course, DetectorParams()).extent_search == pytest.approx((1 - 0.333) / 0.333, rel=1e-3)
    # the guide's search region and azimuth tolerance use the design's base radius
    from vision.camera import Camera
    from vision.geometry import View
    from vision.guide import PosePrior, predict
    from vision.params import GuideParams

    cam = Camera.default((640, 360))
    prior = PosePrior(np.array([0.0, 1.0]), np.zeros((2, 3)) + [0, 0, -20.0], np.stack([np.eye(3)] * 2),
                      np.ones(2, bool), np.full(2, 0.03), np.full(2, 0.02)).at(0.5)
    wide = dict(AIR_GATE, base_width=8.0)
    pred = predict(course_of_track(_load(tmp_path, lambda d: d.update(pylon=wide))), prior,
                   View.from_attitude(cam, 0.0, 0.0, 0.0), cam, GuideParams())
    assert len(pred.radius) and np.all(pred.radius == 4.0)


@pytest.mark.parametrize(("design", "message"), [
    ({"shap": "asymmetric"}, "top level pylon design: unknown key 'shap'"),
    ({"shape": "oblique"}, "key 'shape' = 'oblique', expected one of ['symmetric', 'asymmetric']"),
    ({"fabric": "striped"}, "key 'fabric' = 'striped'"),
    ({"base_width": "wide"}, "key 'base_width' must be a number from 0.1 to 50.0 m"),
    ({"top_width": 6.0}, "key 'top_width' = 6 m wider than 'base_width' = 5 m"),
    ({"bands": [[0.5, 0.2]]}, "key 'bands' item 1 = [0.5, 0.2]: expected [from, to]"),
    ({"bands": [[0.1, 0.5], [0.4, 0.6]]}, "key 'bands': [0.1, 0.5] and the next band overlap"),
    ({"bands": "top third"}, "key 'bands' must be a list"),
    ({"fabric": "white"}, "white fabric needs 'bands'"),
    ("asymmetric", "top level pylon design: expected a mapping, got str"),
])
def test_a_bad_design_is_one_error_naming_file_place_and_key(tmp_path, design, message):
    with pytest.raises(RacepathError) as err:
        _load(tmp_path, lambda d: d.update(pylon=design))
    assert str(err.value).startswith(str(tmp_path / "gates.yaml")) and message in str(err.value)


def test_a_gates_design_error_names_the_gate_and_a_base_wider_than_the_gate_is_refused(tmp_path):
    gid = DEFAULT["gates"][1]["id"]
    with pytest.raises(RacepathError, match=f"gate '{gid}' pylon design: unknown key 'colour'"):
        _load(tmp_path, lambda d: d["gates"][1].update(pylon={"colour": "blue"}))
    with pytest.raises(RacepathError, match=f"gate '{gid}': pylons .* m apart but 40 m wide at the base"):
        _load(tmp_path, lambda d: d["gates"][1].update(pylon={"base_width": 40.0}))
