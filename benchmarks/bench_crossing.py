"""The cost of measuring the deviation from the expert pose at every junction crossing.

    python benchmarks/bench_crossing.py [--episodes 10] [--rounds 3]

Runs the same seeded episodes of the heuristic policy in the default env (image
observations, 960x720 frames perceived every step), bare and wrapped in
:class:`~cathlog.control.crossing.MeasureCrossings`, alternating which goes first in each
round (medians over rounds, min-max in brackets), and checks that both took the same steps
(measuring must not change a run). Under load the difference of two noisy wall times is
noise, so the wrapper's own work is also timed directly (its ``_measure`` per crossing, its
state snapshot per step): with the designated pose cached per junction (the default), and
without the cache (``cache=False``: the oracle plans every crossing; the cost of the first
crossing of each junction), and with ``pose="vision"`` (never cached).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from cathlog.control.crossing import CrossingConfig, MeasureCrossings
from cathlog.control.policies import HeuristicPolicy
from cathlog.sim.env import BifurcationNavEnv


class Timed(MeasureCrossings):
    """MeasureCrossings that adds up the time of its own work."""

    def __init__(self, env, config):
        super().__init__(env, config)
        self.measure_s, self.measures = 0.0, 0

    def _measure(self, event, info):
        start = time.perf_counter()
        try:
            return super()._measure(event, info)
        finally:
            self.measure_s += time.perf_counter() - start
            self.measures += 1


def run(env, episodes: int) -> tuple[float, int, list]:
    """(seconds, steps, tip trace) of ``episodes`` seeded episodes of the heuristic."""
    policy = HeuristicPolicy(env)
    steps, trace = 0, []
    start = time.perf_counter()
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            steps += 1
            trace.append(tuple(np.round(info["tip_px"], 6)))
            done = terminated or truncated
    return time.perf_counter() - start, steps, trace


def med(xs: list[float]) -> str:
    return f"{1e3 * statistics.median(xs):.2f} ms [{1e3 * min(xs):.2f}-{1e3 * max(xs):.2f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    print(f"load average: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    envs = {
        "bare": BifurcationNavEnv(),
        "cached": Timed(BifurcationNavEnv(), CrossingConfig()),
        "uncached": Timed(BifurcationNavEnv(), CrossingConfig(cache=False)),
        "vision": Timed(BifurcationNavEnv(), CrossingConfig(pose="vision")),
    }
    times: dict[str, list[float]] = {name: [] for name in envs}
    per_crossing: dict[str, list[float]] = {name: [] for name in envs if name != "bare"}
    names = list(envs)
    for r in range(args.rounds):
        traces = {}
        for name in names[r % len(names) :] + names[: r % len(names)]:  # rotate the order
            env = envs[name]
            if isinstance(env, Timed):
                env.measure_s, env.measures = 0.0, 0
            seconds, steps, traces[name] = run(env, args.episodes)
            times[name].append(seconds / steps)
            if isinstance(env, Timed):
                per_crossing[name].append(env.measure_s / max(1, env.measures))
        assert all(t == traces["bare"] for t in traces.values()), "measuring changed the run"
    crossings = envs["cached"].measures
    rounds = f"{args.episodes} episodes x {args.rounds} rounds"
    print(f"{rounds}: {steps} steps, {crossings} crossings a round")
    print(f"env step, bare: {med(times['bare'])}")
    for name in per_crossing:
        steps_worth = statistics.median(per_crossing[name]) / statistics.median(times["bare"])
        print(
            f"  {name:<9} step {med(times[name])}; the wrapper's work per crossing "
            f"{med(per_crossing[name])} = {steps_worth:.2f} bare steps"
        )
    print(f"load average: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
