"""``cathlog bench NAME``: measured speeds, printed side by side from one run.

These machines are noisy, so each benchmark interleaves its variants in rounds and reports the
median of each and their ratio, measured in the same process, never an absolute target in a test.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cathlog import constants as K
from cathlog.errors import ConfigError

BENCHMARKS = ("sim",)


@dataclass(frozen=True)
class BenchConfig:
    name: str  # which benchmark
    phantom: str = K.DEFAULT_PHANTOM
    steps: int = 2000  # env steps per variant per round
    rounds: int = 3  # interleaved rounds; the median is reported

    def __post_init__(self) -> None:
        if self.name not in BENCHMARKS:
            raise ConfigError(
                f"unknown benchmark {self.name!r}; choose one of {', '.join(BENCHMARKS)}"
            )
        if self.steps < 10 or self.rounds < 1:
            raise ConfigError("--steps must be >= 10 and --rounds >= 1")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = BenchConfig("sim")
    parser.add_argument("name", choices=BENCHMARKS, help="what to measure")
    parser.add_argument("--phantom", default=d.phantom, help="phantom (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=d.steps, help="steps per variant per round")
    parser.add_argument("--rounds", type=int, default=d.rounds, help="interleaved rounds")


def main(args: argparse.Namespace) -> int:
    config = BenchConfig(args.name, args.phantom, args.steps, args.rounds)
    if config.name == "sim":
        for line in bench_sim(config):
            print(line)
    return 0


def steps_per_second(env, actions: np.ndarray, per_step: Callable[[], object] | None) -> float:
    """Env steps/s over ``actions`` (resetting at episode ends), calling ``per_step`` each step."""
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if per_step is not None:
            per_step()
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def bench_sim(config: BenchConfig) -> list[str]:
    """Env steps/s at the default resolution on one core: physics only (ground-truth
    observation), with rendering, and with perception in the loop (the default image mode)."""
    from cathlog.progress import progress
    from cathlog.sim.env import BifurcationNavEnv

    env = BifurcationNavEnv(phantom=config.phantom, obs_mode="privileged")
    seeing = BifurcationNavEnv(phantom=config.phantom)  # obs_mode="image"
    actions = np.random.default_rng(0).uniform(-1, 1, (config.steps, 2)).astype(np.float32)
    few = actions[: max(10, config.steps // 10)]  # perception is ~50x slower per step
    physics, rendered, perceived = [], [], []
    for _ in progress(range(config.rounds), desc="bench sim", unit="round"):
        physics.append(steps_per_second(env, actions, None))
        rendered.append(steps_per_second(env, actions, env.frame))
        perceived.append(steps_per_second(seeing, few, None))
    p, r, v = statistics.median(physics), statistics.median(rendered), statistics.median(perceived)
    spec = env.camera.spec
    render_us, vision_us = 1e6 / r - 1e6 / p, 1e6 / v - 1e6 / r
    return [
        f"cathlog bench sim: phantom {env.phantom.name}, {config.steps} random-action steps x "
        f"{config.rounds} interleaved rounds, one process on one core ({os.cpu_count()} present)",
        f"  physics only          {p:10.0f} steps/s  ({1e6 / p:7.1f} us/step)",
        f"  with rendering {spec.width_px}x{spec.height_px} {r:8.0f} steps/s  "
        f"({1e6 / r:7.1f} us/step)",
        f"  with perception (image) {v:11.0f} steps/s  ({1e6 / v:7.1f} us/step)",
        f"  ratio physics/rendered {p / r:9.1f} x   (render share of a step: {1 - r / p:.0%})",
        f"  perception per frame   {vision_us / 1e3:9.2f} ms = {vision_us / render_us:.1f} x the "
        f"render ({render_us / 1e3:.2f} ms)",
    ]
