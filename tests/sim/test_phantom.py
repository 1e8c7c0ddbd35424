import copy
import json

import numpy as np
import pytest

from cathlog.errors import PhantomError
from cathlog.sim.catalog import load_phantom
from cathlog.sim.phantom import builtin_names, parse_phantom


def _doc(example_y_path):
    return json.loads(example_y_path.read_text())


def _parse(doc):
    return parse_phantom(json.dumps(doc), "bad.json")


def test_example_from_design_loads(example_y_path):
    p = load_phantom(example_y_path)
    assert p.root == "trunk"
    assert set(p.vessels) == {"trunk", "left", "right"}
    assert p.route() == ["trunk", "left"]
    # both daughters leave at the trunk's end
    assert p.vessels["left"].branch_arc == pytest.approx(p.vessels["trunk"].length, abs=0.5)
    # scalar and per-point radii
    assert p.vessels["trunk"].radius(10.0) == pytest.approx(5.0)
    assert p.vessels["left"].radius(0.0) == pytest.approx(4.0, abs=0.05)
    assert p.vessels["left"].radius(p.vessels["left"].length) == pytest.approx(3.2, abs=0.05)
    # the route length is trunk + 30 mm into the left daughter
    assert p.route_length() == pytest.approx(p.vessels["left"].branch_arc + 30.0, abs=0.01)


@pytest.mark.parametrize("name", ["renal", "arch", "tortuous"])
def test_builtin_phantoms_fit_the_camera_and_leave_the_plane(name):
    p = load_phantom(name)
    assert name in builtin_names()
    for v in p.vessels.values():
        px = p.camera.to_px(v.pos)
        assert (px[:, 0] >= 0).all() and (px[:, 0] <= p.camera.width_px).all(), v.id
        assert (px[:, 1] >= 0).all() and (px[:, 1] <= p.camera.height_px).all(), v.id
    assert any(np.ptp(v.pos[:, 2]) > 5.0 for v in p.vessels.values()), "no out-of-plane branch"
    assert sum(len(b) for b in p.branches.values()) >= 3


def test_renal_follows_the_paper_layout():
    p = load_phantom("renal")
    cam = p.camera
    entry, target = cam.to_px(p.entry_point), cam.to_px(p.target_point)
    assert entry[0] > cam.width_px * 0.75 and entry[1] > cam.height_px * 0.75  # lower right
    assert target[0] < cam.width_px * 0.4 and target[1] < cam.height_px * 0.3  # upper left
    assert p.route() == ["iliac_r", "aorta", "renal_l"]
    assert {"iliac_l", "renal_r"} <= set(p.vessels)


def _mutate(doc, path, value):
    doc = copy.deepcopy(doc)
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("format",), "cathlog.phantom/0", "format: expected 'cathlog.phantom/1'"),
        (("vessels", 1, "id"), "trunk", "a unique id"),
        (("vessels", 1, "id"), None, "vessels[1].id"),
        (("vessels", 1, "parent"), "aorta", "'aorta'"),
        (("vessels", 0, "centerline"), [[0.0, 0.0, 0.0]], "at least 2 points"),
        (("vessels", 2, "radius"), 0.0, "vessels[2] ('right').radius: expected a positive number"),
        (("vessels", 1, "radius"), [4.0, -1.0, 3.5, 3.2], "positive number"),
        (("vessels", 1, "radius"), [4.0, 3.5], "one radius per point (4)"),
        (("target", "arc_mm"), 500.0, "target.arc_mm: expected an arc length within vessel 'left'"),
        (("target", "vessel"), "nowhere", "target.vessel"),
        (("entry", "vessel"), "left", "the root vessel 'trunk'"),
        (("camera", "mm_per_px"), -1, "camera.mm_per_px"),
    ],
)
def test_each_malformation_gets_one_clear_error(example_y_path, path, value, message):
    doc = _mutate(_doc(example_y_path), path, value)
    with pytest.raises(PhantomError) as err:
        _parse(doc)
    assert "bad.json" in str(err.value)
    assert message in str(err.value)


def test_child_off_its_parent_reports_the_distance(example_y_path):
    doc = _mutate(_doc(example_y_path), ("vessels", 2, "centerline", 0), [0.0, 20.0, 0.0])
    with pytest.raises(PhantomError, match=r"'right'.*centerline\[0\].*20\.00 mm away"):
        _parse(doc)


def test_cycle_is_refused(example_y_path):
    doc = _doc(example_y_path)
    doc["vessels"][0]["parent"] = "left"
    with pytest.raises(PhantomError, match="no cycles"):
        _parse(doc)


def test_json_syntax_error_names_the_line():
    text = '{\n  "format": "cathlog.phantom/1",\n  "name": oops\n}'
    with pytest.raises(PhantomError, match=r"bad.json: not valid JSON at line 3"):
        parse_phantom(text, "bad.json")


def test_missing_file_and_unknown_name():
    with pytest.raises(PhantomError, match="not a built-in phantom"):
        load_phantom("no-such-phantom")


def test_tree_distance_goes_through_the_junction(example_y_path):
    p = load_phantom(example_y_path)
    b = p.vessels["left"].branch_arc
    # from 10 mm into the right daughter to 30 mm into the left one
    assert p.tree_distance("right", 10.0, "left", 30.0) == pytest.approx(40.0, abs=0.3)
    assert p.tree_distance("trunk", 5.0, "left", 30.0) == pytest.approx(b - 5.0 + 30.0, abs=0.01)
