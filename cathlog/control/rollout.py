"""Run episodes of a policy in an env: the loop ``cathlog sim``, ``demo`` and ``record`` share."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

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


def make_policy(name: str, env, seed: int | None = None) -> Policy:
    """A scripted policy by name (``heuristic``, ``random``). A checkpoint (``PATH.zip``) is
    loaded by :func:`cathlog.train.policy.make_policy`, which falls back to this one."""
    if name == "heuristic":
        return HeuristicPolicy(env)
    if name == "route-heuristic":
        return RouteHeuristicPolicy(env)
    if name == "random":
        return RandomPolicy(seed)
    if name.endswith(".zip"):
        raise ConfigError(
            f"--policy {name!r}: a checkpoint is loaded by cathlog.train.policy.make_policy "
            "(cathlog sim and cathlog record pass it); this loader runs scripted policies only"
        )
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
