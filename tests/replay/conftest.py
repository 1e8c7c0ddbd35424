"""Small recordings to replay: expert demonstrator and heuristic episodes, written once."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

from cathlog import constants as K
from cathlog.control.rollout import make_policy, run_episode
from cathlog.record.session import RecordConfig, run
from cathlog.record.wrapper import RecordEpisodes
from cathlog.record.writer import Recorder


def record(out: Path, **kwargs) -> Path:
    """``cathlog record`` into ``out``; returns the recording's path."""
    config = RecordConfig(out=str(out), **{"frames": "raw", **kwargs})  # bit-exact replays
    return Path(run(config, progress=False)["path"])


@pytest.fixture(scope="session")
def expert_recording(tmp_path_factory) -> Path:
    """Two expert-demonstrator episodes in renal, image observations, frames every state."""
    return record(tmp_path_factory.mktemp("expert"), policy="expert", episodes=2, seed=3)


@pytest.fixture(scope="session")
def heuristic_recording(tmp_path_factory) -> Path:
    """Two heuristic episodes in arch, every second frame."""
    out = tmp_path_factory.mktemp("heuristic")
    return record(out, policy="heuristic", episodes=2, phantom="arch", seed=5, frame_every=2)


@pytest.fixture(scope="session")
def frameless_recording(tmp_path_factory) -> Path:
    """Two heuristic episodes recorded without frames."""
    return record(tmp_path_factory.mktemp("frameless"), episodes=2, frame_every=0)


class _NoTruth(gym.Wrapper):
    """What a real camera records: perception, no ground truth."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        info.pop(K.INFO_TRUE_POSE, None)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info.pop(K.INFO_TRUE_POSE, None)
        return obs, reward, terminated, truncated, info


@pytest.fixture(scope="session")
def truthless_recording(tmp_path_factory) -> Path:
    """Two heuristic episodes whose perception records carry no ground truth."""
    from dataclasses import asdict

    from cathlog.record.session import phantom_file
    from cathlog.sim.env import BifurcationNavEnv

    path = tmp_path_factory.mktemp("truthless") / "run.mcap"
    env = BifurcationNavEnv()
    policy = make_policy("heuristic", env)
    with Recorder(
        path, config={"env": asdict(env.config)}, seed=0, phantom=phantom_file(env.phantom.path)
    ) as rec:
        wrapped = RecordEpisodes(_NoTruth(env), rec)
        for i in range(2):
            run_episode(wrapped, policy, i, i)
    return path
