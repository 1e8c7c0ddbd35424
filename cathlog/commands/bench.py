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
from typing import Literal

import numpy as np

from cathlog import constants as K
from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.errors import ConfigError
from cathlog.progress import progress
from cathlog.sim.env import BifurcationNavEnv
from cathlog.vision.perception import PerceptionConfig

BENCHMARKS = ("sim",)


@dataclass(frozen=True)
class BenchConfig:
    name: Literal["sim"]  # what to measure
    phantom: str = K.DEFAULT_PHANTOM  # built-in name, JSON path or family:NAME[?pool=N]
    steps: int = 2000  # env steps per variant per round
    rounds: int = 3  # interleaved rounds; the median is reported

    def __post_init__(self) -> None:
        if self.name not in BENCHMARKS:
            raise ConfigError(
                f"unknown benchmark {self.name!r}; choose one of {', '.join(BENCHMARKS)}"
            )
        if self.steps < 10 or self.rounds < 1:
            raise ConfigError("--steps must be >= 10 and --rounds >= 1")


FLAGS = ConfigFlags(BenchConfig, [Flag("name", "name"), "phantom", "steps", "rounds"])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def main(args: argparse.Namespace) -> int:
    config = FLAGS.build(args)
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
    env = BifurcationNavEnv(phantom=config.phantom, obs_mode="privileged")
    seeing = BifurcationNavEnv(phantom=config.phantom)  # obs_mode="image"
    # the junction detector before the roadmap image: the mask's forks, straight-line distance
    old = PerceptionConfig(junctions="mask", along_vessel=False)
    seeing_old = BifurcationNavEnv(phantom=config.phantom, perception=old)
    actions = np.random.default_rng(0).uniform(-1, 1, (config.steps, 2)).astype(np.float32)
    few = actions[: max(10, config.steps // 10)]  # perception is ~50x slower per step
    physics, rendered, perceived, perceived_old = [], [], [], []
    for _ in progress(range(config.rounds), desc="bench sim", unit="round"):
        physics.append(steps_per_second(env, actions, None))
        rendered.append(steps_per_second(env, actions, env.frame))
        perceived.append(steps_per_second(seeing, few, None))
        perceived_old.append(steps_per_second(seeing_old, few, None))
    p, r, v = statistics.median(physics), statistics.median(rendered), statistics.median(perceived)
    v_old = statistics.median(perceived_old)
    spec = env.camera.spec
    render_us, vision_us = 1e6 / r - 1e6 / p, 1e6 / v - 1e6 / r
    return [
        f"cathlog bench sim: phantom {env.phantom.name}, {config.steps} random-action steps x "
        f"{config.rounds} interleaved rounds, one process on one core ({os.cpu_count()} present)",
        f"  physics only          {p:10.0f} steps/s  ({1e6 / p:7.1f} us/step)",
        f"  with rendering {spec.width_px}x{spec.height_px} {r:8.0f} steps/s  "
        f"({1e6 / r:7.1f} us/step)",
        f"  with perception (image) {v:11.0f} steps/s  ({1e6 / v:7.1f} us/step)",
        f"  ... old junction detector {v_old:9.0f} steps/s  ({1e6 / v_old:7.1f} us/step; "
        f"image/old {v / v_old:.2f})",
        f"  ratio physics/rendered {p / r:9.1f} x   (render share of a step: {1 - r / p:.0%})",
        f"  perception per frame   {vision_us / 1e3:9.2f} ms = {vision_us / render_us:.1f} x the "
        f"render ({render_us / 1e3:.2f} ms)",
    ]
