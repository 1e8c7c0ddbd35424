"""A trained checkpoint as a policy: what ``cathlog sim`` and ``cathlog record`` run for
``--policy PATH.zip``.

:func:`make_policy` is :func:`cathlog.control.rollout.make_policy` (the scripted policies by
name) that also loads a ``.zip``; it lives here, with the checkpoint format
(:mod:`cathlog.train.checkpoint`), so that control and record do not depend on training.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np

from cathlog.control import rollout
from cathlog.control.policies import Policy
from cathlog.errors import ConfigError
from cathlog.train.checkpoint import check_observation, load_checkpoint


class CheckpointPolicy:
    """A trained stable-baselines3 policy (a ``.zip`` from ``cathlog train`` or ``model.save``),
    acting deterministically. SAC and TD3 both load; the file is read with
    :func:`cathlog.train.checkpoint.load_checkpoint`, which unpickles nothing from it.
    ``algorithm`` is the registered name a ``cathlog train`` checkpoint carries (``sac-eil``,
    ...), else the learner (``sac``, ``td3``)."""

    def __init__(self, path: str, observation: str | None = None):
        """``observation``: the env's observation version; a checkpoint trained on another is
        refused (:func:`cathlog.train.checkpoint.check_observation`)."""
        if not Path(path).is_file():
            raise ConfigError(
                f"--policy {path!r}: no such checkpoint; give heuristic, random or the path "
                "of a .zip saved by stable-baselines3"
            )
        checkpoint = load_checkpoint(path, flag="--policy")
        if observation is not None:
            check_observation(checkpoint.info, observation, flag="--policy")
        # a policy trained on the last N observations (TrainConfig.obs_history, sac-hil's 2)
        # gets them as training stacked them: gymnasium's FrameStackObservation padded with
        # the reset observation, oldest first, flattened
        self.history = max(1, int(checkpoint.info.config.get("obs_history", 1) or 1))
        self._past: deque[np.ndarray] = deque(maxlen=self.history)
        self.model = checkpoint.model
        self.algorithm = checkpoint.info.algorithm
        self.learner = checkpoint.info.learner

    def reset(self) -> None:
        self._past.clear()

    def act(self, obs: np.ndarray) -> np.ndarray:
        if self.history > 1:
            obs = np.asarray(obs, np.float32)
            if not self._past:  # the episode's first observation pads the history
                self._past.extend([obs] * self.history)
            else:
                self._past.append(obs)
            obs = np.concatenate(list(self._past))
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, np.float32)


def make_policy(name: str, env, seed: int | None = None) -> Policy:
    """A policy by name (``heuristic``, ``random``) or the path of an SB3 ``.zip``."""
    if name.endswith(".zip"):
        return CheckpointPolicy(name, observation=env.unwrapped.config.observation)
    return rollout.make_policy(name, env, seed)
