"""estimate_pose on drawn frames with a known tip, heading and bend offset D."""

from __future__ import annotations

import numpy as np
import pytest

from cathlog.errors import PerceptionError
from cathlog.vision import (
    FAIL_BAD_FRAME,
    FAIL_NO_CATHETER,
    FAIL_NO_TIP,
    estimate_pose,
    segment_threshold,
)
from cathlog.vision.synthetic import draw_catheter_frame


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


@pytest.mark.parametrize("shaft_deg", [150.0, 90.0, -30.0, 200.0])
def test_straight_catheter_has_no_offset(shaft_deg):
    s = draw_catheter_frame(shaft_angle_deg=shaft_deg, entry_px=(480, 360), shaft_len_px=200)
    est = estimate_pose(s.frame, entry_px=s.centerline_px[0])
    assert est.ok and est.failure == ""
    assert abs(est.bend_offset_px) < 1.5
    assert np.hypot(*(est.tip_px - s.tip_px)) < 3.0
    assert _angle_deg(est.heading, s.heading) < 3.0
    assert _angle_deg(est.shaft_dir, s.shaft_dir) < 2.0
    assert est.centerline_px.shape[1] == 2 and len(est.centerline_px) > 100


@pytest.mark.parametrize("shaft_deg", [150.0, 90.0, -30.0, 200.0])
@pytest.mark.parametrize("bend_deg", [35.0, -35.0, 20.0])
def test_bent_catheter_offset_matches_ground_truth(shaft_deg, bend_deg):
    s = draw_catheter_frame(
        shaft_angle_deg=shaft_deg, bend_deg=bend_deg, entry_px=(480, 360), shaft_len_px=200
    )
    est = estimate_pose(s.frame, entry_px=s.centerline_px[0])
    assert est.ok
    assert np.sign(est.bend_offset_px) == np.sign(s.bend_offset_px)
    assert est.bend_offset_px == pytest.approx(s.bend_offset_px, abs=2.5)
    assert np.hypot(*(est.tip_px - s.tip_px)) < 4.0
    assert _angle_deg(est.heading, s.heading) < 5.0


def test_roi_around_the_last_tip_gives_the_same_pose():
    s = draw_catheter_frame(bend_deg=30.0)
    full = estimate_pose(s.frame, entry_px=s.centerline_px[0])
    roi = estimate_pose(
        s.frame, entry_px=s.centerline_px[0], last_tip_px=s.tip_px + np.array([12, -8])
    )
    assert roi.ok and roi.roi.shape == (320, 320)
    assert np.hypot(*(roi.tip_px - full.tip_px)) < 2.0
    assert roi.bend_offset_px == pytest.approx(s.bend_offset_px, abs=2.5)
    assert roi.proximal_by == "border"


def test_roi_without_the_catheter_falls_back_to_the_whole_frame():
    s = draw_catheter_frame(bend_deg=30.0)
    est = estimate_pose(s.frame, entry_px=s.centerline_px[0], last_tip_px=(100.0, 100.0))
    assert est.ok and est.roi.shape == s.frame.shape
    assert np.hypot(*(est.tip_px - s.tip_px)) < 4.0


@pytest.mark.parametrize("entry_end", ["first", "last"])
def test_tip_is_the_end_away_from_the_entry(entry_end):
    # a catheter lying inside the frame: only the entry tells which end is the tip
    s = draw_catheter_frame(
        entry_px=(300, 400), shaft_angle_deg=10.0, shaft_len_px=250, bend_deg=30.0
    )
    proximal, distal = s.centerline_px[0], s.centerline_px[-1]
    entry, tip = (proximal, distal) if entry_end == "first" else (distal, proximal)
    est = estimate_pose(s.frame, entry_px=entry)
    assert est.ok and est.proximal_by == "entry"
    assert np.hypot(*(est.tip_px - tip)) < 6.0


def test_without_entry_the_border_end_is_proximal():
    s = draw_catheter_frame(
        entry_px=(990, 700), shaft_angle_deg=160.0, shaft_len_px=400, bend_deg=-30.0
    )
    est = estimate_pose(s.frame)
    assert est.ok and est.proximal_by == "border"
    assert np.hypot(*(est.tip_px - s.tip_px)) < 4.0


def test_without_entry_or_border_the_straight_end_is_proximal():
    s = draw_catheter_frame(
        entry_px=(300, 400), shaft_angle_deg=10.0, shaft_len_px=250, bend_deg=35.0
    )
    est = estimate_pose(s.frame)
    assert est.ok and est.proximal_by == "straightness"
    assert np.hypot(*(est.tip_px - s.tip_px)) < 4.0


@pytest.mark.parametrize(
    ("frame", "failure"),
    [
        (np.zeros((0, 0), np.uint8), FAIL_BAD_FRAME),
        (np.full((720, 960), 255, np.uint8), FAIL_BAD_FRAME),
        (np.zeros((720, 960), np.uint8), FAIL_BAD_FRAME),
        (
            np.clip(np.random.default_rng(0).normal(175, 6, (720, 960)), 0, 255).astype(np.uint8),
            FAIL_NO_CATHETER,
        ),
    ],
    ids=["empty", "saturated", "black", "no-catheter"],
)
def test_unusable_frames_are_failures_not_crashes(frame, failure):
    est = estimate_pose(frame, entry_px=(900, 650), last_tip_px=(400, 400))
    assert not est.ok and est.failure == failure
    assert np.all(np.isnan(est.tip_px)) and est.centerline_px.shape == (0, 2)


def test_a_fragment_too_short_for_a_tip_is_no_tip():
    s = draw_catheter_frame(
        entry_px=(480, 360), shaft_len_px=30, bend_len_px=20, vessel_width_px=None
    )
    est = estimate_pose(s.frame, entry_px=(480, 360), min_length_px=60.0)
    assert not est.ok and est.failure == FAIL_NO_TIP


@pytest.mark.parametrize(
    "frame", [np.zeros((720, 960, 3), np.uint8), np.zeros((720, 960), np.float64), None]
)
def test_what_is_never_a_frame_raises_a_perception_error(frame):
    with pytest.raises(PerceptionError, match=r"uint8|shape|numpy"):
        estimate_pose(frame, entry_px=(900, 650))


def test_a_segmenter_returning_the_wrong_shape_is_named():
    s = draw_catheter_frame()

    def bad(frame, roi=None):
        return np.zeros((10, 10), bool)

    with pytest.raises(PerceptionError, match="segmenter"):
        estimate_pose(s.frame, segmenter=bad, entry_px=(900, 650))


def test_a_one_argument_segmenter_works_with_and_without_roi():
    s = draw_catheter_frame(bend_deg=30.0)
    calls = []

    def plain(frame):
        calls.append(frame.shape)
        return segment_threshold(frame)

    full = estimate_pose(s.frame, segmenter=plain, entry_px=s.centerline_px[0])
    roi = estimate_pose(s.frame, segmenter=plain, entry_px=s.centerline_px[0], last_tip_px=s.tip_px)
    assert full.ok and roi.ok and roi.roi.shape == (320, 320) and len(calls) == 2
    assert roi.bend_offset_px == pytest.approx(s.bend_offset_px, abs=2.5)
