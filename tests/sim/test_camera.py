import numpy as np
import pytest

from cathlog.sim.camera import Camera, CameraConfig
from cathlog.sim.catalog import load_phantom
from cathlog.sim.catheter import CatheterSim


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


def test_the_contrast_roadmap_holds_the_dye_the_view_rays_cross():
    import json

    from cathlog.sim.phantom import parse_phantom

    doc = {
        "format": "cathlog.phantom/1",
        "camera": {"width_px": 400, "height_px": 300, "mm_per_px": 0.2, "center_mm": [0, 0]},
        "vessels": [
            {"id": "main", "parent": None, "centerline": [[0, -28, 0], [0, 28, 0]], "radius": 5},
            # in plane, leaving sideways: inside its parent it adds nothing
            {
                "id": "side",
                "parent": "main",
                "centerline": [[0, -10, 0], [30, -10, 0]],
                "radius": 2,
            },
            # towards the camera, over its parent: its depth adds to the parent's
            {
                "id": "up",
                "parent": "main",
                "centerline": [[0, 8, 0], [0, 14, 8], [0, 20, 16]],
                "radius": 2,
            },
        ],
        "entry": {"vessel": "main"},
        "target": {"vessel": "side", "arc_mm": 10.0, "tolerance_mm": 2.0},
    }
    cam = Camera(parse_phantom(json.dumps(doc)))
    t = cam.dye_thickness()

    def at(x, y):
        col, row = np.round(cam.to_px(np.array([x, y, 0.0]))).astype(int)
        return float(t[row, col])

    assert at(0, -20) == pytest.approx(10.0, abs=0.4)  # a tube's diameter at its axis
    assert at(4.9, -20) < 2.5  # thin at its wall
    assert at(0, -10) == pytest.approx(10.0, abs=0.4)  # the side branch's root: no extra
    assert at(15, -10) == pytest.approx(4.0, abs=0.3)
    assert at(0, 15) > 14.0  # the branch above its parent: about 10 + 2 x 2 / cos(53 deg)
    assert at(20, 20) == 0.0
    road = cam.roadmap()
    assert road.dtype == np.uint8 and road.shape == (300, 400)
    assert road[cam.to_px(np.array([0, 15, 0]))[1].astype(int), 200] < road[170, 200]
    assert cam.roadmap() is road  # taken once
