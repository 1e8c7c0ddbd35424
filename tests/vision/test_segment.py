"""Segmentation: the classical threshold segmenter and frame checks, on drawn frames."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cathlog.errors import ConfigError, PerceptionError
from cathlog.vision import (
    FAIL_BAD_FRAME,
    ThresholdSegmenter,
    check_frame,
    mask_iou,
    roi_around,
    segment_threshold,
)
from cathlog.vision.synthetic import draw_catheter_frame


@pytest.mark.parametrize("noise_sigma", [4.0, 8.0])
@pytest.mark.parametrize("method", ["local", "otsu"])
def test_threshold_segmenter_finds_the_catheter(noise_sigma, method):
    s = draw_catheter_frame(bend_deg=30.0, noise_sigma=noise_sigma)
    mask = ThresholdSegmenter(method=method)(s.frame)
    assert mask.shape == s.frame.shape and mask.dtype == bool
    assert mask_iou(mask, s.mask) > 0.85


def test_vessel_walls_and_dark_blobs_are_not_the_catheter():
    s = draw_catheter_frame(bend_deg=-20.0, vessel_width_px=120)
    frame = s.frame.copy()
    cv2.circle(frame, (100, 100), 25, 40, -1)  # a dark compact blob larger than the catheter
    mask = segment_threshold(frame)
    assert not mask[100, 100]
    assert mask_iou(mask, s.mask) > 0.85


def test_roi_limits_the_mask_to_the_roi():
    s = draw_catheter_frame(bend_deg=30.0)
    roi = roi_around(s.tip_px, 80, s.frame.shape)
    mask = segment_threshold(s.frame, roi)
    inside = np.zeros_like(mask)
    inside[roi.slices] = True
    assert mask.any() and not (mask & ~inside).any()
    assert mask_iou(mask, s.mask & inside) > 0.85


def test_roi_around_clips_to_the_frame():
    roi = roi_around(np.array([5.0, 700.0]), 50, (720, 960))
    assert (roi.row0, roi.row1, roi.col0, roi.col1) == (650, 720, 0, 55)
    assert roi.shape == (70, 55)


def test_check_frame_accepts_a_camera_frame():
    assert check_frame(draw_catheter_frame().frame) == ""


@pytest.mark.parametrize(
    "frame",
    [
        np.zeros((0, 0), np.uint8),
        np.zeros((8, 8), np.uint8) + 170,
        np.full((720, 960), 255, np.uint8),
        np.zeros((720, 960), np.uint8),
        np.full((720, 960), 170, np.uint8),
    ],
    ids=["empty", "tiny", "saturated", "black", "featureless"],
)
def test_check_frame_flags_unusable_frames(frame):
    assert check_frame(frame) == FAIL_BAD_FRAME
    assert not segment_threshold(frame).any()


@pytest.mark.parametrize(
    ("frame", "words"),
    [
        (np.zeros((72, 96, 3), np.uint8), ["(H, W)", "(72, 96, 3)", "cvtColor"]),
        (np.zeros((72, 96), np.float32), ["uint8", "float32"]),
        ([[0, 1], [2, 3]], ["numpy array", "list"]),
    ],
    ids=["colour", "float", "list"],
)
def test_check_frame_rejects_what_is_never_a_frame(frame, words):
    with pytest.raises(PerceptionError) as info:
        check_frame(frame)
    for word in words:
        assert word in str(info.value)


def test_threshold_segmenter_config_is_checked():
    with pytest.raises(ConfigError, match="method"):
        ThresholdSegmenter(method="adaptive")


def test_component_stats_are_opencvs():
    """Area and bounding box per component as connectedComponentsWithStats gives them
    (issue 21: the stats are computed from the labelled pixels, not OpenCV's full scan)."""
    from cathlog.vision.segment import component_stats

    rng = np.random.default_rng(5)
    for trial in range(60):
        shape = (int(rng.integers(1, 90)), int(rng.integers(1, 90)))
        mask = (rng.random(shape) < rng.uniform(0.02, 0.7)).astype(np.uint8)
        mask *= np.uint8(1 + trial % 200)  # any non-zero value is foreground
        if trial % 7 == 0:  # a frame's worth, with a catheter in it
            mask = (draw_catheter_frame(seed=trial).frame < 60).astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1:
            continue
        # keep_catheter_component labels with connectedComponents: OpenCV's same labels
        plain = cv2.connectedComponents(mask, connectivity=8)[1]
        assert np.array_equal(plain, labels)
        area, width, height = component_stats(mask, plain)
        assert np.array_equal(area, stats[1:, cv2.CC_STAT_AREA])
        assert np.array_equal(width, stats[1:, cv2.CC_STAT_WIDTH])
        assert np.array_equal(height, stats[1:, cv2.CC_STAT_HEIGHT])
