import numpy as np
import pytest

from cathlog.sim.camera import Camera, CameraConfig
from cathlog.sim.catheter import CatheterSim
from cathlog.sim.phantom import load_phantom


@pytest.fixture
def scene():
    phantom = load_phantom("renal")
    sim = CatheterSim(phantom)
    sim.reset(0.4)
    sim.translate(20.0, np.random.default_rng(0))
    return phantom, sim


def test_tiny_camera_mask_agrees_with_ground_truth(scene):
    phantom, sim = scene
    cam = Camera(phantom, CameraConfig(width_px=192, height_px=144))
    frame = cam.render(sim, np.random.default_rng(1))
    assert frame.image.shape == (144, 192) and frame.image.dtype == np.uint8
    # every projected catheter point is inside the drawn mask
    pts = np.round(cam.to_px(sim.shaft_points())).astype(int)
    assert frame.catheter_mask[pts[:, 1], pts[:, 0]].all()
    # and the mask is a thin curve, not a blob: about length x width pixels
    length_px = np.sum(np.linalg.norm(np.diff(frame.catheter_px, axis=0), axis=1))
    assert frame.catheter_mask.sum() < 3 * (length_px + 2) * 2
    # the tip pixel is the projected tip
    np.testing.assert_allclose(frame.tip_px, cam.to_px(sim.pose().tip))
    # the catheter lies in the lumen the vessel mask shows
    assert frame.vessel_mask[pts[:, 1], pts[:, 0]].mean() > 0.95


def test_default_camera_contrast_and_ground_truth(scene):
    phantom, sim = scene
    cam = Camera(phantom)
    frame = cam.render(sim, np.random.default_rng(1))
    assert frame.image.shape == (720, 960)
    cath = frame.image[frame.catheter_mask].mean()
    lumen = frame.image[frame.vessel_mask & ~frame.catheter_mask].mean()
    outside = frame.image[~frame.vessel_mask].mean()
    assert cath < lumen - 80, "the catheter must be clearly darker than the lumen"
    assert lumen > outside, "saline lumen brighter than the silicone"
    # catheter width about its diameter in px (1.33 mm / 0.1163 mm/px = 11.4 px)
    assert round(sim.config.diameter_mm / phantom.camera.mm_per_px) == 11
    # ground-truth bend offset: the signed distance of the tip from the shaft line, in px
    pose = sim.pose()
    t = pose.shaft_tangent[:2] / np.linalg.norm(pose.shaft_tangent[:2])
    rel = (pose.tip - pose.bend_point)[:2]
    expected = (t[0] * rel[1] - t[1] * rel[0]) / phantom.camera.mm_per_px
    assert frame.bend_offset_px == pytest.approx(expected)
    assert abs(frame.bend_offset_px) > 5
    assert frame.vessel == sim.tip_vessel


def test_frames_are_reproducible_and_vary_with_the_generator(scene):
    phantom, sim = scene
    cam = Camera(phantom)
    a = cam.render(sim, np.random.default_rng(5)).image
    b = cam.render(sim, np.random.default_rng(5)).image
    c = cam.render(sim, np.random.default_rng(6)).image
    np.testing.assert_array_equal(a, b)
    assert np.abs(a.astype(int) - c).mean() > 1.0


def test_blur_along_the_catheter_equals_a_full_frame_blur(scene):
    import cv2

    phantom, sim = scene
    cam = Camera(phantom)
    sharp = cam.background.copy()
    pts = cam.to_px(sim.shaft_points())
    poly = [np.round(pts * 16).astype(np.int32)]
    cv2.polylines(sharp, poly, False, 40, 11, cv2.LINE_AA, 4)
    full = cv2.GaussianBlur(sharp, (0, 0), cam._sigma)
    np.testing.assert_array_equal(cam._blur_near(sharp, pts, 11), full)
