"""``cathlog sim``: run episodes of a scripted policy in a phantom; one line per episode."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass

from cathlog import constants as K
from cathlog.control.rollout import POLICIES, make_policy, run_episodes, summarize
from cathlog.errors import ConfigError


@dataclass(frozen=True)
class SimConfig:
    phantom: str = K.DEFAULT_PHANTOM  # built-in name or path to a cathlog.phantom/1 file
    episodes: int = 10  # how many episodes
    policy: str = "heuristic"  # heuristic | random | PATH.zip (an SB3 / cathlog checkpoint)
    seed: int = 0  # episode i is reset with seed + i
    json: bool = False  # print JSON lines instead of text

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")
        if self.policy not in POLICIES and not self.policy.endswith(".zip"):
            raise ConfigError(
                f"--policy must be one of {', '.join(POLICIES)} or the path of a checkpoint "
                f".zip, got {self.policy!r}"
            )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = SimConfig()
    parser.add_argument(
        "--phantom", default=d.phantom, help="built-in name or JSON path (default: %(default)s)"
    )
    parser.add_argument(
        "--episodes", type=int, default=d.episodes, help="number of episodes (default: %(default)s)"
    )
    parser.add_argument(
        "--policy",
        default=d.policy,
        help=f"{' | '.join(POLICIES)} | PATH.zip (a trained checkpoint; default: %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=d.seed,
        help="base seed; episode i uses seed+i (default: %(default)s)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object per episode")


def main(args: argparse.Namespace) -> int:
    from cathlog.sim.env import BifurcationNavEnv

    config = SimConfig(args.phantom, args.episodes, args.policy, args.seed, args.json)
    env = BifurcationNavEnv(phantom=config.phantom)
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
