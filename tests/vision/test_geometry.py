"""Shaft line, bend offset D (and the paper's eq. 5), heading and the D -> angle maps."""

from __future__ import annotations

import numpy as np
import pytest

from cathlog.errors import ConfigError
from cathlog.vision import (
    bend_offset,
    cross2,
    fit_shaft_line,
    paper_bend_offset,
    px_to_xy,
    rotation_error_linear,
    rotation_from_offset,
    tip_heading,
)
from cathlog.vision.synthetic import catheter_centerline


def test_px_to_xy_flips_rows_and_cross2_is_counter_clockwise():
    assert np.array_equal(px_to_xy(np.array([3.0, 4.0])), [3.0, -4.0])
    assert cross2([1.0, 0.0], [0.0, 1.0]) == 1.0


def test_vertical_shaft_has_a_direction_but_no_slope():
    pts = np.column_stack([np.full(50, 100.0), np.linspace(500.0, 300.0, 50)])  # going up
    line = fit_shaft_line(pts)
    assert np.allclose(line.direction, [0.0, 1.0])
    assert np.isnan(line.k) and np.isnan(line.b)
    assert line.rms_px < 1e-9


def test_sloped_shaft_reports_k_and_b_in_x_right_y_up():
    x = np.linspace(0.0, 100.0, 30)
    y = 0.5 * x + 10.0  # y up
    line = fit_shaft_line(np.column_stack([x, -y]))
    assert line.k == pytest.approx(0.5) and line.b == pytest.approx(10.0)
    assert line.direction[0] > 0


@pytest.mark.parametrize(
    ("tip_px", "expected"),
    [((50.0, -10.0), 10.0), ((50.0, 10.0), -10.0), ((-20.0, 0.0), 0.0)],
    ids=["left", "right", "on-line"],
)
def test_bend_offset_sign_is_left_of_travel(tip_px, expected):
    # shaft from (0, 0) running towards +x; tip above (row -10) is on the left
    assert bend_offset(np.array(tip_px), np.zeros(2), np.array([1.0, 0.0])) == pytest.approx(
        expected
    )


@pytest.mark.parametrize("shaft_deg", [20.0, -60.0, 160.0, 250.0])
@pytest.mark.parametrize("bend_deg", [30.0, -30.0])
def test_paper_eq5_matches_ours_for_shafts_towards_plus_x(shaft_deg, bend_deg):
    line = catheter_centerline((500.0, 400.0), shaft_deg, 200.0, 100.0, bend_deg)
    shaft = fit_shaft_line(line[:150])
    ours = bend_offset(line[-1], shaft.point_px, shaft.direction)
    paper = paper_bend_offset(line[-1], shaft.k, shaft.b)
    assert np.sign(ours) == np.sign(bend_deg)
    assert abs(paper) == pytest.approx(abs(ours))
    assert paper == pytest.approx(ours if shaft.direction[0] > 0 else -ours)


def test_tip_heading_is_the_tangent_at_the_tip_of_a_bend():
    line = catheter_centerline((100.0, 400.0), 0.0, 100.0, 100.0, 35.0, step_px=1.0)
    h = tip_heading(line, 40.0)
    assert np.degrees(np.arctan2(h[1], h[0])) == pytest.approx(35.0, abs=0.5)


def test_rotation_from_offset_is_arccos_of_the_relative_offset():
    assert rotation_from_offset(30.0, 30.0) == pytest.approx(0.0)
    assert rotation_from_offset(0.0, 30.0) == pytest.approx(90.0)
    assert rotation_from_offset(-30.0, 30.0) == pytest.approx(180.0)
    assert rotation_from_offset(15.0, 30.0) == pytest.approx(60.0)
    assert rotation_from_offset(45.0, 30.0) == pytest.approx(0.0)  # clipped
    # D = D_max cos θ: θ and -θ give the same D, so G returns |θ|
    theta = np.array([20.0, -20.0, 110.0, -110.0])
    d = 30.0 * np.cos(np.radians(theta))
    assert np.allclose(rotation_from_offset(d, 30.0), np.abs(theta))
    with pytest.raises(ConfigError, match="d_max_px"):
        rotation_from_offset(1.0, 0.0)


def test_rotation_error_linear_is_the_papers_map():
    assert rotation_error_linear(80.0) == pytest.approx(0.0)
    assert rotation_error_linear(0.0) == pytest.approx(90.0)
    assert np.allclose(rotation_error_linear(np.array([40.0, 60.0])), [45.0, 22.5])
