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
    from cathlog.sim.phantom import load_phantom

    phantom = load_phantom("tortuous")
    camera = Camera(phantom)
    true = camera.to_px(phantom.bifurcation_points())
    raw = find_bifurcations(camera.vessel_mask, refine=False)
    refined = find_bifurcations(camera.vessel_mask)
    assert len(refined) == len(true) == 2

    def error(points):
        return max(np.min(np.hypot(*(points - t).T)) for t in true)

    assert error(refined) < 15.0 < error(raw)
