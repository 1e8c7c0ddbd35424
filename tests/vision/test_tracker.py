"""PoseTracker: re-acquisition after a failure, reuse of the last valid estimate, counters."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from cathlog.errors import ConfigError
from cathlog.vision import PoseTracker, TrackerConfig, estimate_pose
from cathlog.vision.synthetic import draw_catheter_frame

GOOD = draw_catheter_frame(bend_deg=25.0)
BAD = np.full(GOOD.frame.shape, 255, np.uint8)  # saturated: a detection failure
ENTRY = GOOD.centerline_px[0]


class Camera:
    """Hands out queued frames, then bad ones; counts calls."""

    def __init__(self, frames):
        self.frames = list(frames)
        self.calls = 0

    def __call__(self):
        self.calls += 1
        return self.frames.pop(0) if self.frames else BAD


def _tracker(camera, **config):
    estimate = functools.partial(estimate_pose, entry_px=ENTRY)
    return PoseTracker(estimate, camera, TrackerConfig(**config))


def test_a_good_frame_is_fresh_and_primes_the_roi():
    tracker = _tracker(Camera([GOOD.frame, GOOD.frame]))
    first = tracker.update()
    second = tracker.update()
    assert first.source == "fresh" and first.ok
    assert second.estimate.roi.shape == (320, 320)  # searched around the last tip
    assert second.counters.frames == 2 and second.counters.failures == 0


def test_a_failure_is_reacquired():
    camera = Camera([GOOD.frame])
    tracker = _tracker(camera, max_reacquire=2)
    result = tracker.update(BAD)
    assert result.source == "reacquired" and result.ok
    assert camera.calls == 1
    c = result.counters
    assert (c.frames, c.failures, c.reacquisitions, c.reuses) == (2, 1, 1, 0)


def test_consecutive_failures_reuse_the_last_valid_estimate():
    camera = Camera([])
    tracker = _tracker(camera, max_reacquire=2)
    valid = tracker.update(GOOD.frame).estimate
    result = tracker.update(BAD)
    assert result.source == "reused" and result.estimate is valid
    c = result.counters
    assert (c.frames, c.failures, c.reacquisitions, c.reuses) == (4, 3, 2, 1)
    assert c.consecutive_failures == 1 and camera.calls == 2
    again = tracker.update(BAD)
    assert again.source == "reused" and again.counters.consecutive_failures == 2
    assert tracker.update(GOOD.frame).counters.consecutive_failures == 0


def test_nothing_to_reuse_or_too_many_reuses_is_a_failure():
    tracker = _tracker(Camera([]), max_reacquire=0, max_reuse=1)
    assert tracker.update(BAD).source == "failed"
    tracker.update(GOOD.frame)
    assert tracker.update(BAD).source == "reused"
    result = tracker.update(BAD)
    assert result.source == "failed" and not result.ok
    assert result.estimate.failure == "bad_frame"


def test_reset_forgets_everything():
    tracker = _tracker(Camera([]))
    tracker.update(GOOD.frame)
    tracker.reset()
    assert tracker.last_valid is None and tracker.counters.updates == 0
    assert tracker.update(BAD).source == "failed"


def test_tracker_config_is_checked():
    with pytest.raises(ConfigError, match="max_reacquire"):
        TrackerConfig(max_reacquire=-1)
