"""Expert transitions straight from the demonstrator (no recording, no dataset), for tests
that exercise the trainer rather than the dataset loader."""

from __future__ import annotations

import numpy as np

from cathlog import constants as K
from cathlog.control.demonstrator import make_demonstrator
from cathlog.sim.env import BifurcationNavEnv, EnvConfig
from cathlog.train.expert_data import ExpertData


def demonstrations(env_config: EnvConfig, episodes: int = 3, seed: int = 0) -> ExpertData:
    """``episodes`` demonstrator episodes in ``env_config``'s env as :class:`ExpertData`."""
    env = BifurcationNavEnv(env_config)
    wrapped, policy = make_demonstrator(env)
    cols: dict[str, list] = {k: [] for k in ("obs", "act", "rew", "next", "done", "corr", "ep")}
    for e in range(episodes):
        obs, _ = wrapped.reset(seed=seed + e)
        policy.reset()
        while True:
            nxt, reward, terminated, truncated, info = wrapped.step(policy.act(obs))
            cols["obs"].append(obs)
            cols["act"].append(info[K.INFO_EXECUTED_ACTION])
            cols["rew"].append(reward)
            cols["next"].append(nxt)
            cols["done"].append(terminated)
            cols["corr"].append(info[K.INFO_IS_INTERVENTION])
            cols["ep"].append(e)
            obs = nxt
            if terminated or truncated:
                break
    env.close()
    return ExpertData(
        observations=np.asarray(cols["obs"], np.float32),
        actions=np.asarray(cols["act"], np.float32),
        rewards=np.asarray(cols["rew"], np.float32),
        next_observations=np.asarray(cols["next"], np.float32),
        dones=np.asarray(cols["done"], np.float32),
        is_intervention=np.asarray(cols["corr"], bool),
        episodes=episodes,
        source="demonstrator",
    )
