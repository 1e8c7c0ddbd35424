"""Route planning on the roadmap's centerline graph: from the entry to the marked target."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cathlog.vision.roadmap import JunctionMap, find_bifurcations, route_at


def _tube_mask(shape, pieces):
    img = np.zeros(shape, np.uint8)
    for a, b, width in pieces:
        cv2.line(img, a, b, 1, width)
    return img.astype(bool)


@pytest.fixture(scope="module")
def side_branch_map():
    # a parent up the image from the entry at the bottom; one side branch to the right at row
    # 200, leaving up-right
    mask = _tube_mask((400, 300), [((150, 395), (150, 5), 40), ((150, 200), (290, 120), 20)])
    points = find_bifurcations(mask)
    return JunctionMap.build(mask, points, entry_px=np.array([150.0, 395.0])), points


def test_a_route_into_the_side_branch_turns_right_and_the_parent_is_the_other_way(
    side_branch_map,
):
    jm, points = side_branch_map
    plan = jm.route_to(np.array([270.0, 131.0]))
    assert plan is not None and jm.route_to(np.array([270.0, 131.0])) is plan  # planned once
    route = plan.route
    assert np.hypot(*(route.points_px[0] - [150, 395])) < 25  # from the entry ...
    assert np.hypot(*(route.points_px[-1] - [270, 131])) < 6  # ... to the target
    assert len(route.junction_arc_px) == 1
    assert route.junction_arc_px[0] == pytest.approx(395 - points[0, 1], abs=25)
    at = route_at(route, 50.0, 0.0)  # in the parent, before the junction
    assert at.junction == 0 and at.junction_px == pytest.approx(
        route.junction_arc_px[0] - 50, abs=1
    )
    turn = at.way_in[0] * at.way_out[1] - at.way_in[1] * at.way_out[0]
    assert at.way_in @ np.array([0.0, 1.0]) > 0.95  # up the parent
    assert turn < -0.3  # the route turns right (clockwise) into the branch
    assert at.other_out @ np.array([0.0, 1.0]) > 0.9  # the other way: straight on up
    past = route_at(route, route.junction_arc_px[0] + 20, 0.0)
    assert past.junction == -1 and past.remaining_px == pytest.approx(route.length_px - past.arc_px)


def test_a_tip_in_the_wrong_way_is_off_the_route_by_how_deep_it_went(side_branch_map):
    jm, points = side_branch_map
    plan = jm.route_to(np.array([270.0, 131.0]))  # the route enters the branch
    on = plan.locate(np.array([150.0, 300.0]))
    start_row = plan.route.points_px[0, 1]  # the skeleton's end, a little above the entry
    assert on is not None and on[1] == 0.0 and on[0] == pytest.approx(start_row - 300, abs=3)
    arc, off = plan.locate(np.array([150.0, 60.0]))  # went on up the parent past it
    assert off == pytest.approx(points[0, 1] - 60, abs=25)  # along the skeleton
    at = route_at(plan.route, arc, off)
    assert at.junction == 0 and at.junction_px == off  # the junction it left the route at
    straight = jm.route_to(np.array([150.0, 20.0]))  # a route straight on up the parent
    arc, off = straight.locate(np.array([260.0, 137.0]))
    assert off > 30  # in the branch now
    assert straight.route.other_out[0] @ np.array([0.87, 0.5]) > 0.85  # the branch's way


def test_a_target_off_the_roadmap_has_no_route(side_branch_map):
    jm, _ = side_branch_map
    assert jm.route_to(np.array([10.0, 10.0])) is None
