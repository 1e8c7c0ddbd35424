"""Tiny training worlds: a 192x144 camera, ground-truth observations, 8-unit networks."""

from __future__ import annotations

import dataclasses

import pytest

from cathlog.sim.camera import CameraConfig
from cathlog.sim.env import EnvConfig
from cathlog.train.config import TrainConfig
from tests.train.demos import demonstrations

TINY_ENV = EnvConfig(camera=CameraConfig(width_px=192, height_px=144), obs_mode="privileged")


def tiny_config(tmp_path, algo: str = "sac", **overrides) -> TrainConfig:
    """A run of a few short episodes that still passes the warm-up and the correction start."""
    base = TrainConfig(
        algo=algo,
        episodes=6,
        seed=3,
        env=TINY_ENV,
        expert_data="in-memory",
        out=str(tmp_path / algo),
        net_arch=(8,),
        disc_net_arch=(8,),
        batch_size=16,
        disc_batch_size=16,
        buffer_size=2_000,
        learning_starts=16,
        warmup_episodes=2,
        schedule_episodes=6,
        correction_start=2,
        hil_start=2,
        bc_steps=20,
        checkpoint_every=3,
        progress=False,
    )
    return dataclasses.replace(base, **overrides)


@pytest.fixture(scope="session")
def expert():
    """Two demonstrator episodes in the tiny world."""
    return demonstrations(TINY_ENV, episodes=2, seed=900)
