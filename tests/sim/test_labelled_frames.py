import numpy as np

from cathlog.sim.camera import CameraConfig
from cathlog.sim.labelled_frames import generate_frames


def test_generated_frames_carry_their_ground_truth():
    fs = generate_frames(6, seed=3, camera=CameraConfig(width_px=192, height_px=144))
    assert fs.images.shape == (6, 144, 192) and fs.images.dtype == np.uint8
    assert fs.catheter_masks.shape == fs.images.shape and fs.catheter_masks.dtype == bool
    assert fs.phantoms == ("renal", "arch", "tortuous") * 2
    for img, mask, tip in zip(fs.images, fs.catheter_masks, fs.tip_px, strict=True):
        assert mask.sum() > 0
        # the catheter is the dark part of the frame, and the tip lies on it
        assert img[mask].mean() < img[~mask].mean() - 50
        c, r = np.round(tip).astype(int)
        assert mask[max(r - 2, 0) : r + 3, max(c - 2, 0) : c + 3].any()


def test_same_seed_same_frames_and_noise_scale_zero_is_clean():
    cam = CameraConfig(width_px=96, height_px=72)
    a, b = generate_frames(3, 1, camera=cam), generate_frames(3, 1, camera=cam)
    np.testing.assert_array_equal(a.images, b.images)
    clean = generate_frames(3, 1, camera=cam, noise_scale=0.0)
    np.testing.assert_array_equal(clean.catheter_masks, a.catheter_masks)
    assert not np.array_equal(clean.images, a.images)
