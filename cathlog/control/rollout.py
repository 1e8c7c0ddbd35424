"""Run episodes of a policy in an env: the loop ``cathlog sim``, ``demo`` and ``record`` share."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cathlog import constants as K
from cathlog.control.policies import HeuristicPolicy, Policy, RandomPolicy, RouteHeuristicPolicy
from cathlog.errors import ConfigError

POLICIES = ("heuristic", "route-heuristic", "random")


@dataclass(frozen=True)
class EpisodeResult:
    """The outcome of one episode (what ``cathlog sim`` prints per line)."""

    episode: int
    seed: int
    success: bool
    steps: int
    episode_return: float
    sim_time_s: float
    failure: str  # "" on success
    vessel: str  # where the tip ended
    target_distance_mm: float


class CheckpointPolicy:
    """A trained stable-baselines3 policy (a ``.zip`` from ``cathlog train`` or ``model.save``),
    acting deterministically. SAC and TD3 both load; the file is read with
    :func:`cathlog.train.checkpoint.load_checkpoint`, which unpickles nothing from it.
    ``algorithm`` is the registered name a ``cathlog train`` checkpoint carries (``sac-eil``,
    ...), else the learner (``sac``, ``td3``)."""

    def __init__(self, path: str, observation: str | None = None):
        """``observation``: the env's observation version; a checkpoint trained on another is
        refused (:func:`cathlog.train.checkpoint.check_observation`)."""
        from cathlog.train.checkpoint import check_observation, load_checkpoint

        if not Path(path).is_file():
            raise ConfigError(
                f"--policy {path!r}: no such checkpoint; give heuristic, random or the path "
                "of a .zip saved by stable-baselines3"
            )
        checkpoint = load_checkpoint(path, flag="--policy")
        if observation is not None:
            check_observation(checkpoint.info, observation, flag="--policy")
        self.model = checkpoint.model
        self.algorithm = checkpoint.info.algorithm
        self.learner = checkpoint.info.learner

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, np.float32)


def make_policy(name: str, env, seed: int | None = None) -> Policy:
    """A policy by name (``heuristic``, ``random``) or the path of an SB3 ``.zip``."""
    if name == "heuristic":
        return HeuristicPolicy(env)
    if name == "route-heuristic":
        return RouteHeuristicPolicy(env)
    if name == "random":
        return RandomPolicy(seed)
    if name.endswith(".zip"):
        return CheckpointPolicy(name, observation=env.unwrapped.config.observation)
    raise ConfigError(
        f"--policy must be one of {', '.join(POLICIES)} or a stable-baselines3 .zip, got {name!r}"
    )


def run_episode(
    env, policy: Policy, episode: int, seed: int, on_step: Callable[[dict], None] | None = None
) -> EpisodeResult:
    """One episode from ``env.reset(seed=seed)`` to termination or truncation."""
    obs, info = env.reset(seed=seed)
    policy.reset()
    while True:
        obs, _reward, terminated, truncated, info = env.step(policy.act(obs))
        if on_step is not None:
            on_step(info)
        if terminated or truncated:
            break
    return EpisodeResult(
        episode=episode,
        seed=seed,
        success=bool(info[K.INFO_IS_SUCCESS]),
        steps=int(info["step"]),
        episode_return=float(info["episode_return"]),
        sim_time_s=float(info[K.INFO_SIM_TIME_S]),
        failure=str(info[K.INFO_FAILURE]),
        vessel=str(info[K.INFO_VESSEL]),
        target_distance_mm=float(info[K.INFO_TARGET_DISTANCE_MM]),
    )


def run_episodes(env, policy: Policy, episodes: int, seed: int) -> Iterator[EpisodeResult]:
    """Episode i is reset with seed ``seed + i``, so any single episode can be replayed."""
    for i in range(episodes):
        yield run_episode(env, policy, i, seed + i)


def summarize(results: list[EpisodeResult]) -> dict[str, float]:
    ok = [r for r in results if r.success]
    return {
        "episodes": len(results),
        "successes": len(ok),
        "success_rate": len(ok) / len(results) if results else float("nan"),
        "mean_steps": float(np.mean([r.steps for r in results])) if results else float("nan"),
        "mean_steps_success": float(np.mean([r.steps for r in ok])) if ok else float("nan"),
        "mean_sim_time_s": float(np.mean([r.sim_time_s for r in results]))
        if results
        else float("nan"),
    }
