"""Bifurcations from vessel masks: one point per junction, spurs pruned; the one ahead."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cathlog.vision import find_bifurcations, nearest_bifurcation_ahead
from cathlog.vision.synthetic import draw_y_mask


@pytest.mark.parametrize("wall_noise_px", [0.0, 5.0])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_y_has_one_bifurcation_near_the_junction(wall_noise_px, seed):
    mask = draw_y_mask(
        junction_px=(120.0, 110.0), width_px=24, wall_noise_px=wall_noise_px, seed=seed
    )
    points = find_bifurcations(mask)
    assert points.shape == (1, 2)
    # the skeleton's branch point is the centre of the largest disc in the fork, which lies
    # up to a radius (12 px) from where the centerlines meet
    assert np.hypot(*(points[0] - [120.0, 110.0])) < 12.0


def test_without_pruning_wall_noise_makes_false_junctions():
    mask = draw_y_mask(wall_noise_px=5.0, seed=0)
    assert len(find_bifurcations(mask, min_branch_px=0.0, spur_relative=0.0)) > 1


def test_two_forks_give_two_points_and_a_tube_none():
    mask = draw_y_mask((240, 480), junction_px=(120.0, 110.0)) | draw_y_mask(
        (240, 480), junction_px=(360.0, 110.0)
    )
    points = find_bifurcations(mask)
    assert points.shape == (2, 2)
    assert np.allclose(np.sort(points[:, 0]), [120.0, 360.0], atol=3.0)
    tube = np.zeros((100, 300), np.uint8)
    cv2.line(tube, (10, 50), (290, 60), 1, 30)
    assert find_bifurcations(tube.astype(bool)).shape == (0, 2)
    assert find_bifurcations(np.zeros((50, 50), bool)).shape == (0, 2)


def test_nearest_bifurcation_ahead_ignores_those_behind():
    points = np.array([[100.0, 100.0], [100.0, 300.0], [100.0, 250.0]])
    tip = np.array([100.0, 200.0])
    up = np.array([0.0, 1.0])  # x right, y up: towards smaller rows
    assert nearest_bifurcation_ahead(points, tip, up) == (0, pytest.approx(100.0))
    assert nearest_bifurcation_ahead(points, tip, -up) == (2, pytest.approx(50.0))
    assert nearest_bifurcation_ahead(points, tip, np.array([1.0, 0.0])) is None
    assert nearest_bifurcation_ahead(np.zeros((0, 2)), tip, up) is None


def test_refined_junctions_sit_where_the_simulated_centerlines_meet():
    from cathlog.sim.camera import Camera
    from cathlog.sim.catalog import load_phantom

    phantom = load_phantom("tortuous")
    camera = Camera(phantom)
    true = camera.to_px(phantom.bifurcation_points())
    raw = find_bifurcations(camera.vessel_mask, refine=False)
    refined = find_bifurcations(camera.vessel_mask)
    assert len(refined) == len(true) == 2

    def error(points):
        return max(np.min(np.hypot(*(points - t).T)) for t in true)

    assert error(refined) < 15.0 < error(raw)


def _tube_mask(shape, pieces):
    """A mask of thick line pieces ((x0, y0), (x1, y1), width) in px."""
    img = np.zeros(shape, np.uint8)
    for a, b, width in pieces:
        cv2.line(img, a, b, 1, width)
    return img.astype(bool)


def test_two_side_branches_close_together_stay_two_junctions():
    # a parent up the image (60 px wide) with two 26 px side branches 30 px apart, left and
    # right (the renal arteries: 5 mm apart on a 13 mm aorta): one fork region, two daughters
    mask = _tube_mask(
        (400, 400),
        [((200, 390), (200, 10), 60), ((200, 215), (20, 185), 26), ((200, 185), (380, 145), 26)],
    )
    points = find_bifurcations(mask)
    assert len(points) == 2
    rows = np.sort(points[:, 1])
    np.testing.assert_allclose(rows, [185.0, 215.0], atol=8.0)
    np.testing.assert_allclose(points[:, 0], 200.0, atol=4.0)


@pytest.fixture(scope="module")
def builtin_roadmaps():
    from cathlog.sim.camera import Camera
    from cathlog.sim.catalog import load_phantom
    from cathlog.sim.phantom import builtin_names
    from cathlog.vision.roadmap import roadmap_junctions

    out = {}
    for name in builtin_names():
        phantom = load_phantom(name)
        camera = Camera(phantom)
        out[name] = (phantom, camera, roadmap_junctions(camera.roadmap()))
    return out


def test_every_junction_of_the_built_ins_is_found_in_the_roadmap_image(builtin_roadmaps):
    from cathlog.vision.roadmap import KIND_SHADING

    for name, (phantom, camera, found) in builtin_roadmaps.items():
        true = camera.to_px(phantom.bifurcation_points())
        assert len(found.points_px) == len(true), name
        mm = phantom.camera.mm_per_px
        for t in true:  # within 6 mm (the arch's daughters curve inside their parent)
            assert np.min(np.hypot(*(found.points_px - t).T)) * mm < 6.0, (name, t)
        assert len(found.allowance_px) == len(found.kinds) == len(true)
    # the superior mesenteric artery runs towards the camera over the aorta: no fork in the
    # mask, found by its shading; the carotid's daughters overlap in the image
    assert KIND_SHADING in builtin_roadmaps["renal"][2].kinds
    assert builtin_roadmaps["carotid"][2].kinds == (KIND_SHADING,)
    assert len(find_bifurcations(builtin_roadmaps["carotid"][1].vessel_mask)) == 0


def test_the_roadmap_mask_is_segmented_from_the_image_alone(builtin_roadmaps):
    _phantom, camera, found = builtin_roadmaps["renal"]
    agree = np.mean(found.vessel_mask == camera.vessel_mask)
    assert agree > 0.98  # the lumens, from the pixels (the renderer's mask is not used)


def test_along_vessel_distance_to_the_junction_ahead():
    from cathlog.vision.roadmap import JunctionMap

    # parent up the image from the entry at the bottom; one side branch at row 200
    mask = _tube_mask((400, 300), [((150, 395), (150, 5), 40), ((150, 200), (290, 120), 20)])
    points = find_bifurcations(mask)
    jm = JunctionMap.build(mask, points, entry_px=np.array([150.0, 395.0]))
    found = jm.ahead(np.array([156.0, 300.0]))  # off the centerline by 6 px: no matter
    assert found is not None and found[1] == pytest.approx(300.0 - points[0, 1], abs=4.0)
    assert jm.ahead(np.array([150.0, 150.0])) is None  # beyond it: behind
    assert jm.ahead(np.array([260.0, 137.0])) is None  # in the branch: behind
    # the catheter's centerline puts the foot behind a tip that leans towards the branch
    line = np.stack([np.full(60, 150.0), np.linspace(300.0, 241.0, 60)], axis=1)
    bent = np.vstack([line, [[158.0, 232.0]]])
    near = jm.ahead(bent[-1], bent, back_px=40.0)
    assert near is not None and near[1] < 40.0
