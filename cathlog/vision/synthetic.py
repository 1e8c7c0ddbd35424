"""Tiny synthetic camera frames with a known answer, for tests and benchmarks.

These follow the camera frame contract of ``cathlog.sim``'s renderer (a grayscale uint8 image,
bright noisy background, a dark antialiased catheter about 11 px wide) closely enough to test
the perception code on, without depending on the simulator. The catheter is a straight shaft
from ``entry_px`` followed by a constant-curvature bend ending at the tip, so the tip, the
heading and the bend offset D are known in closed form.

Conventions: points are pixels ``(col, row)``; directions and angles are in the x-right, y-up
frame (x = col, y = -row), angles in degrees counter-clockwise from +x.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# cv2 draws at sub-pixel precision with fixed-point coordinates: 2**_SHIFT steps per pixel.
_SHIFT = 4


@dataclass(frozen=True, eq=False)
class SyntheticCatheter:
    """A drawn catheter and its ground truth.

    Attributes:
        frame: (H, W) uint8 camera frame.
        mask: (H, W) bool, the catheter's pixels (drawn without antialiasing).
        centerline_px: (N, 2) float px (col, row), the drawn centerline, proximal to distal.
        tip_px: (2,) float px, the distal end of the centerline.
        heading: (2,) unit vector (x right, y up), the distal direction at the tip.
        shaft_dir: (2,) unit vector (x right, y up), the shaft's direction of travel.
        bend_offset_px: D = cross2(shaft_dir, tip - entry) in the x-right, y-up frame, px.
    """

    frame: np.ndarray
    mask: np.ndarray
    centerline_px: np.ndarray
    tip_px: np.ndarray
    heading: np.ndarray
    shaft_dir: np.ndarray
    bend_offset_px: float


def unit_from_deg(angle_deg: float) -> np.ndarray:
    """Unit vector (x right, y up) at ``angle_deg`` counter-clockwise from +x; shape (2,)."""
    a = np.deg2rad(angle_deg)
    return np.array([np.cos(a), np.sin(a)])


def catheter_centerline(
    entry_px: tuple[float, float],
    shaft_angle_deg: float,
    shaft_len_px: float,
    bend_len_px: float = 100.0,
    bend_deg: float = 0.0,
    step_px: float = 1.0,
) -> np.ndarray:
    """Centerline of a straight shaft followed by a constant-curvature bend.

    Args:
        entry_px: (col, row) px, the proximal end.
        shaft_angle_deg: direction of the shaft, deg counter-clockwise from +x (y up).
        shaft_len_px: straight length, px.
        bend_len_px: arc length of the distal bend, px.
        bend_deg: total turning angle of the bend, deg; > 0 turns left (counter-clockwise).
        step_px: spacing of the returned points along the arc, px.

    Returns:
        (N, 2) float px (col, row), proximal to distal.
    """
    u = unit_from_deg(shaft_angle_deg)
    s_shaft = np.arange(0.0, shaft_len_px, step_px)
    shaft_xy = s_shaft[:, None] * u[None, :]
    s_bend = np.append(np.arange(0.0, bend_len_px, step_px), bend_len_px)
    kappa = np.deg2rad(bend_deg) / bend_len_px  # rad/px
    phi = np.deg2rad(shaft_angle_deg) + kappa * s_bend
    if abs(kappa) < 1e-12:
        bend_xy = s_bend[:, None] * u[None, :]
    else:
        # integral of (cos, sin)(phi0 + kappa s) ds
        phi0 = np.deg2rad(shaft_angle_deg)
        bend_xy = np.stack(
            [
                (np.sin(phi) - np.sin(phi0)) / kappa,
                (np.cos(phi0) - np.cos(phi)) / kappa,
            ],
            axis=1,
        )
    xy = np.concatenate([shaft_xy, shaft_len_px * u + bend_xy])
    return np.column_stack([entry_px[0] + xy[:, 0], entry_px[1] - xy[:, 1]])


def _poly(points_px: np.ndarray) -> np.ndarray:
    return np.round(points_px * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)


def draw_catheter_frame(
    shape: tuple[int, int] = (720, 960),
    *,
    entry_px: tuple[float, float] = (900.0, 650.0),
    shaft_angle_deg: float = 150.0,
    shaft_len_px: float = 400.0,
    bend_len_px: float = 100.0,
    bend_deg: float = 0.0,
    width_px: int = 11,
    catheter_gray: float = 50.0,
    background_gray: float = 175.0,
    noise_sigma: float = 6.0,
    vessel_width_px: int | None = 90,
    seed: int = 0,
) -> SyntheticCatheter:
    """Draw a frame with one catheter (and optionally the vessel lumen it lies in).

    The background has a brightness gradient, Gaussian noise and a slight blur; the vessel is a
    slightly darker band with dark walls along the catheter's centerline; the catheter is an
    antialiased dark curve with round caps.

    Args:
        shape: (H, W) of the frame, px.
        entry_px, shaft_angle_deg, shaft_len_px, bend_len_px, bend_deg: see
            :func:`catheter_centerline`.
        width_px: catheter width, px.
        catheter_gray, background_gray: gray levels (0-255).
        noise_sigma: standard deviation of the additive Gaussian noise, gray levels.
        vessel_width_px: lumen width drawn around the catheter, px; None for no vessel.
        seed: seed of the noise.
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    line = catheter_centerline(entry_px, shaft_angle_deg, shaft_len_px, bend_len_px, bend_deg)
    rows, cols = np.mgrid[0:h, 0:w]
    # a slow left-to-right and top-to-bottom brightness drift, as under real illumination
    img = background_gray + 12.0 * (cols / w - 0.5) + 8.0 * (rows / h - 0.5)
    if vessel_width_px:
        lumen = np.zeros(shape, np.uint8)
        ext = np.vstack([line, line[-1] + 3 * (line[-1] - line[-10])])
        cv2.polylines(lumen, [_poly(ext)], False, 255, vessel_width_px + 6, cv2.LINE_AA, _SHIFT)
        inner = np.zeros(shape, np.uint8)
        cv2.polylines(inner, [_poly(ext)], False, 255, vessel_width_px, cv2.LINE_AA, _SHIFT)
        wall = (lumen.astype(float) - inner) / 255.0
        img = img - 35.0 * wall - 12.0 * inner / 255.0
    ink = np.zeros(shape, np.uint8)
    cv2.polylines(ink, [_poly(line)], False, 255, width_px, cv2.LINE_AA, _SHIFT)
    alpha = ink.astype(float) / 255.0
    img = img * (1.0 - alpha) + catheter_gray * alpha
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    img = img + rng.normal(0.0, noise_sigma, shape)
    frame = np.clip(np.round(img), 0, 255).astype(np.uint8)

    mask = np.zeros(shape, np.uint8)
    cv2.polylines(mask, [_poly(line)], False, 1, width_px, cv2.LINE_8, _SHIFT)
    u = unit_from_deg(shaft_angle_deg)
    heading = unit_from_deg(shaft_angle_deg + bend_deg)
    tip = line[-1]
    d_xy = np.array([tip[0] - entry_px[0], -(tip[1] - entry_px[1])])
    d = float(u[0] * d_xy[1] - u[1] * d_xy[0])
    return SyntheticCatheter(frame, mask.astype(bool), line, tip, heading, u, d)


def draw_y_mask(
    shape: tuple[int, int] = (240, 240),
    *,
    junction_px: tuple[float, float] = (120.0, 110.0),
    trunk_deg: float = -90.0,
    branch_degs: tuple[float, float] = (135.0, 45.0),
    length_px: float = 150.0,
    width_px: int = 24,
    wall_noise_px: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """A Y-shaped vessel mask: a trunk and two branches meeting at ``junction_px``.

    Args:
        shape: (H, W), px.
        junction_px: (col, row) px, where the three centerlines meet.
        trunk_deg: direction from the junction down the trunk, deg (x right, y up).
        branch_degs: directions from the junction along each branch, deg.
        length_px: length of each limb, px (limbs may leave the image).
        width_px: vessel width, px.
        wall_noise_px: amplitude of random bumps added to the walls, px.
        seed: seed of the wall bumps.

    Returns:
        (H, W) bool mask, True inside the lumen.
    """
    rng = np.random.default_rng(seed)
    img = np.zeros(shape, np.uint8)
    j = np.asarray(junction_px, float)
    for ang in (trunk_deg, *branch_degs):
        u = unit_from_deg(ang)
        end = j + length_px * np.array([u[0], -u[1]])
        cv2.line(img, tuple(_poly(j)[0, 0]), tuple(_poly(end)[0, 0]), 1, width_px, 8, _SHIFT)
    if wall_noise_px > 0:
        # small blobs on the wall: the kind of noise that makes skeleton spurs
        edge = np.argwhere(cv2.morphologyEx(img, cv2.MORPH_GRADIENT, np.ones((3, 3))) > 0)
        for r, c in edge[rng.choice(len(edge), size=max(1, len(edge) // 40), replace=False)]:
            cv2.circle(img, (int(c), int(r)), int(rng.uniform(1, wall_noise_px)), 1, -1)
    return img.astype(bool)
