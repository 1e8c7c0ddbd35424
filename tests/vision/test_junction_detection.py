"""The env's image-based ``at_bifurcation``: in time before every junction crossed."""

from __future__ import annotations

import numpy as np
import pytest

from cathlog import constants as K
from cathlog.errors import ConfigError
from cathlog.sim.env import BifurcationNavEnv
from cathlog.vision.perception import PerceptionConfig


def _leads(env: BifurcationNavEnv, seed: int) -> list[float]:
    """Constant 2 mm pushes; per junction crossed, the farthest (mm before it, within 15 mm)
    that the image-based detection fired."""
    action = np.array([2.0 / env.config.max_translation_mm, 0.0], np.float32)
    _, info = env.reset(seed=seed)
    history, leads = [], []
    for _ in range(60):
        history.append((env.sim.state.depth, bool(info[K.INFO_AT_BIFURCATION])))
        before, arc_before = env.sim.state.depth, env.sim.tip_arc
        _, _, terminated, truncated, info = env.step(action)
        for event in info["branch_events"]:
            arc = float(event.split("->")[0].split("@")[1][:-2])
            crossing = before + arc - arc_before
            fired = [crossing - d for d, f in history if f and 0 < crossing - d <= 15.0]
            leads.append(max(fired, default=0.0))
        if terminated or truncated or len(leads) >= 3:
            break
    return leads


@pytest.mark.parametrize(("phantom", "seed"), [("renal", 3), ("carotid", 0)])
def test_junctions_are_detected_in_time_from_the_image(phantom, seed):
    env = BifurcationNavEnv(phantom=phantom, max_steps=200)
    leads = _leads(env, seed)
    assert leads and min(leads) >= 5.0, leads


def test_the_old_detection_stays_available_and_misses_the_overlapping_daughters():
    old = PerceptionConfig(junctions="mask", along_vessel=False)
    env = BifurcationNavEnv(phantom="carotid", max_steps=200, perception=old)
    assert len(env.perceiver.bifurcations_px) == 0
    assert _leads(env, 0) == [0.0]
    with pytest.raises(ConfigError, match="junctions"):
        PerceptionConfig(junctions="phantom")
