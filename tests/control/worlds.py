"""Small worlds for the expert-in-the-loop tests: tiny cameras, ground-truth observations."""

from __future__ import annotations

import numpy as np

from cathlog.sim.camera import CameraConfig
from cathlog.sim.env import BifurcationNavEnv

TINY = CameraConfig(width_px=192, height_px=144)


def make_env(phantom: str = "renal", camera: CameraConfig | None = TINY) -> BifurcationNavEnv:
    """Privileged observations (the env's own perception is not under test here)."""
    kwargs = {} if camera is None else {"camera": camera}
    return BifurcationNavEnv(phantom=phantom, obs_mode="privileged", **kwargs)


def drive_to_zone(env: BifurcationNavEnv, seed: int = 0, stop_mm: float = 5.0) -> None:
    """Reset and push (no rotation) until the next branch point is ``stop_mm`` ahead or less."""
    env.reset(seed=seed)
    while env.next_branch_mm() > stop_mm + 0.5:
        push = (env.next_branch_mm() - stop_mm) / env.sim.config.slip_factor
        env.step(np.array([min(1.0, push / env.config.max_translation_mm), 0.0]))
