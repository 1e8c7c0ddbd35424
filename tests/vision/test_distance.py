"""distance_transform: exact Euclidean distances, the same on every call."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from cathlog.sim.env import BifurcationNavEnv
from cathlog.vision.segment import ThresholdSegmenter
from cathlog.vision.skeleton import distance_transform


def test_the_distance_transform_is_exact_and_reproducible():
    """On this catheter crop OpenCV's precise transform is off by one float32 bit at a pixel
    (and from call to call elsewhere): the skeleton's Q1 then moved between two runs."""
    env = BifurcationNavEnv(obs_mode="privileged")
    env.reset(seed=42)
    catheter = ThresholdSegmenter()(env.frame().image).astype(np.uint8)
    x, y, w, h = cv2.boundingRect(catheter)
    mask = np.pad(catheter[y : y + h, x : x + w], 1)
    exact = ndimage.distance_transform_edt(mask).astype(np.float32)
    outputs = []
    for offset in range(12):  # copies at other places in memory, as a long run makes them
        buffer = np.zeros(mask.size + 64, np.uint8)
        moved = buffer[offset : offset + mask.size].reshape(mask.shape)
        moved[:] = mask
        outputs.append(distance_transform(moved))
    assert all(np.array_equal(out, exact) for out in outputs)
    assert outputs[0].dtype == np.float32 and outputs[0].max() > 4.0
