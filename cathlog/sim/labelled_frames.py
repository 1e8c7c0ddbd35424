"""Labelled camera frames for perception: random catheter states, rendered with ground truth.

The segmentation U-Net is trained on what the simulator makes (nothing is downloaded), and the
perception accuracy is measured on frames the same way, from other seeds and light/noise
levels. Each sample is a random insertion into a phantom: random base rotations and pushes
(so the tip ends in any vessel, wrong turns included), then one rendered frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from cathlog.sim.camera import Camera, CameraConfig, Frame
from cathlog.sim.catalog import load_phantom
from cathlog.sim.catheter import CatheterConfig, CatheterSim


@dataclass(frozen=True)
class FrameSet:
    """N frames of one camera size with their ground truth (pixels (col, row), x right/y up)."""

    images: np.ndarray  # (N, H, W) uint8
    catheter_masks: np.ndarray  # (N, H, W) bool
    tip_px: np.ndarray  # (N, 2)
    tip_direction: np.ndarray  # (N, 2) unit
    bend_offset_px: np.ndarray  # (N,)
    entry_px: np.ndarray  # (N, 2), where the catheter enters (the insertion side)
    phantoms: tuple[str, ...]  # (N,) phantom of each frame
    vessels: tuple[str, ...]  # (N,) vessel the tip is in


def random_frame(
    sim: CatheterSim, camera: Camera, rng: np.random.Generator, max_pushes: int = 10
) -> Frame:
    """Insert the catheter by a random sequence of rotations and pushes, then render."""
    sim.reset(float(rng.uniform(-math.pi, math.pi)))
    for _ in range(int(rng.integers(0, max_pushes + 1))):
        sim.act(float(rng.uniform(-4.0, 15.0)), float(rng.uniform(-90.0, 90.0)), rng)
    return camera.render(sim, rng)


def generate_frames(
    n: int,
    seed: int,
    phantoms: tuple[str, ...] = ("renal", "arch", "tortuous"),
    camera: CameraConfig | None = None,
    catheter: CatheterConfig | None = None,
    noise_scale: float = 1.0,
) -> FrameSet:
    """``n`` labelled frames, cycling through ``phantoms``; ``noise_scale`` multiplies the
    camera's noise, blur and brightness variation (1.0 = the env's default camera)."""
    camera = camera or CameraConfig()
    camera = replace(
        camera,
        noise_std=camera.noise_std * noise_scale,
        blur_sigma_px=camera.blur_sigma_px * noise_scale,
        brightness_gain=camera.brightness_gain * noise_scale,
        brightness_offset=camera.brightness_offset * noise_scale,
        noise_seed=seed,
    )
    rng = np.random.default_rng(seed)
    worlds = []
    for name in phantoms:
        phantom = load_phantom(name)
        worlds.append((name, CatheterSim(phantom, catheter), Camera(phantom, camera)))
    frames, names = [], []
    for i in range(n):
        name, sim, cam = worlds[i % len(worlds)]
        frames.append((random_frame(sim, cam, rng), cam.to_px(sim.phantom.entry_point)))
        names.append(name)
    return FrameSet(
        images=np.stack([f.image for f, _ in frames]),
        catheter_masks=np.stack([f.catheter_mask for f, _ in frames]),
        tip_px=np.stack([f.tip_px for f, _ in frames]),
        tip_direction=np.stack([f.tip_direction for f, _ in frames]),
        bend_offset_px=np.array([f.bend_offset_px for f, _ in frames]),
        entry_px=np.stack([e for _, e in frames]),
        phantoms=tuple(names),
        vessels=tuple(f.vessel for f, _ in frames),
    )
