"""Tiny studies: a 192x144 camera, ground-truth observations, 8-unit networks, 4 episodes.

``tiny_study`` runs one study end to end once per session (sac and sac-eil-gail, so the
demonstrations and the dataset are in it too); the other tests compare against its runs.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import pytest

from cathlog.experiment import ExperimentConfig, ExperimentResult, profile_config, run_experiment

TINY_TRAIN = (
    "net_arch=[8]",
    "disc_net_arch=[8]",
    "batch_size=16",
    "disc_batch_size=16",
    "buffer_size=2000",
    "learning_starts=16",
    "bc_steps=20",
    "checkpoint_every=0",
)
TINY_ENV = ('camera={"width_px": 192, "height_px": 144}', "obs_mode=privileged")


def tiny(out: Path, **overrides) -> ExperimentConfig:
    """A study of a few short runs; ``overrides`` are ExperimentConfig fields."""
    values = {
        "algos": ("sac",),
        "seeds": 1,
        "episodes": 4,
        "eval_phantoms": ("renal", "arch"),
        "eval_episodes": 2,
        "expert_episodes": 2,
        "expert_frame_every": 0,
        "train_set": TINY_TRAIN,
        "env_set": TINY_ENV,
        "workers": 2,
        "out": str(out),
        "views": False,
        **overrides,
    }
    return profile_config("quick", **values)


@dataclass
class Ran:
    config: ExperimentConfig
    result: ExperimentResult
    progress: str  # what a CI log shows (the stream is not a terminal)
    summary: str  # the final output


def run(config: ExperimentConfig, **kwargs) -> Ran:
    stream, out = io.StringIO(), io.StringIO()
    result = run_experiment(config, stream=stream, out=out, **kwargs)
    return Ran(config, result, stream.getvalue(), out.getvalue())


@pytest.fixture(scope="session")
def tiny_study(tmp_path_factory) -> Ran:
    out = tmp_path_factory.mktemp("study") / "tiny"
    config = tiny(out, algos=("sac", "sac-eil-gail"), expert_frame_every=1, views=True, report=True)
    return run(config)


@pytest.fixture(scope="session")
def ray_instance():
    """A real local Ray instance on loopback, started and stopped here (2 CPUs)."""
    ray = pytest.importorskip("ray")
    ray.init(
        address="local",
        include_dashboard=False,
        num_cpus=2,
        _node_ip_address="127.0.0.1",
        log_to_driver=False,
    )
    try:
        yield ray
    finally:
        ray.shutdown()
