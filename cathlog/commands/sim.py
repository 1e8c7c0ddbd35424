"""``cathlog sim``: run episodes of a policy in a phantom; one line per episode.

The policy is a scripted one (``heuristic``, ``random``) or a trained stable-baselines3
checkpoint (``PATH.zip``), as ``cathlog record`` accepts.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field

from cathlog import constants as K
from cathlog.commands._flags import ConfigFlags
from cathlog.control.rollout import POLICIES, run_episodes, summarize
from cathlog.errors import ConfigError
from cathlog.sim.env import BifurcationNavEnv


@dataclass(frozen=True)
class SimConfig:
    phantom: str = K.DEFAULT_PHANTOM  # built-in name, JSON path or family:NAME[?pool=N]
    # the observation's fields: paper12 (the paper's 12) or route (+ the route to the target,
    # docs/observation.md); --policy route-heuristic needs route
    observation: str = field(default=K.OBS_PAPER12, metadata={"choices": tuple(K.OBS_VERSIONS)})
    episodes: int = 10  # how many episodes (numbered from 0)
    policy: str = "heuristic"  # heuristic | random | PATH.zip (a trained checkpoint)
    seed: int = 0  # base seed; episode i (from 0) is reset with seed + i
    json: bool = False  # print one JSON object per episode instead of text

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")
        if self.policy not in POLICIES and not self.policy.endswith(".zip"):
            raise ConfigError(
                f"--policy must be one of {', '.join(POLICIES)} or the path of a checkpoint "
                f".zip, got {self.policy!r}"
            )


FLAGS = ConfigFlags(SimConfig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def main(args: argparse.Namespace) -> int:
    # cathlog.train loads ~2.8 s of modules more: only when a verb runs, not for its --help
    from cathlog.train.policy import make_policy

    config = FLAGS.build(args)
    env = BifurcationNavEnv(phantom=config.phantom, observation=config.observation)
    policy = make_policy(config.policy, env, config.seed)
    results = []
    for r in run_episodes(env, policy, config.episodes, config.seed):
        results.append(r)
        if config.json:
            print(json.dumps(asdict(r)))
        else:
            outcome = "success" if r.success else f"failed ({r.failure})"
            print(
                f"episode {r.episode:4d} seed {r.seed:6d}  {outcome:22s} steps {r.steps:2d}  "
                f"return {r.episode_return:8.2f}  time {r.sim_time_s:6.1f} s  "
                f"tip in {r.vessel} ({r.target_distance_mm:.1f} mm from target)"
            )
    s = summarize(results)
    print(
        f"{env.phantom.name}: {config.policy} policy, success rate {s['success_rate']:.1%} "
        f"({s['successes']}/{s['episodes']}), mean steps {s['mean_steps']:.2f}, "
        f"mean sim time {s['mean_sim_time_s']:.1f} s"
    )
    return 0
