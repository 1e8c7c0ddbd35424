"""Perception against the simulator's ground truth (the renderer, not drawn test frames)."""

import numpy as np
import pytest

from cathlog.sim.catheter import CatheterConfig
from cathlog.sim.labelled_frames import generate_frames
from cathlog.vision import estimate_pose


@pytest.fixture(scope="module")
def frames():
    return generate_frames(24, seed=11)


def test_tip_and_bend_offset_match_the_renderer(frames):
    bend_px = CatheterConfig().bend_length_mm / 0.1163
    tip_err, d_err, d_err_paper = [], [], []
    for i, image in enumerate(frames.images):
        est = estimate_pose(image, entry_px=frames.entry_px[i], bend_px=bend_px)
        paper = estimate_pose(image, entry_px=frames.entry_px[i])  # line through 30 %
        assert est.ok, est.failure
        tip_err.append(np.linalg.norm(est.tip_px - frames.tip_px[i]))
        d_err.append(abs(est.bend_offset_px - frames.bend_offset_px[i]))
        d_err_paper.append(abs(paper.bend_offset_px - frames.bend_offset_px[i]))
    assert np.median(tip_err) <= 3.0 and np.percentile(tip_err, 95) <= 10.0
    assert np.median(d_err) <= 3.0 and np.percentile(d_err, 95) <= 10.0
    # measuring D from the shaft where the bend starts is what makes it usable on long,
    # curved catheters
    assert np.median(d_err) < np.median(d_err_paper)
