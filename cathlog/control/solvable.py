"""Is a phantom solvable? The expert demonstrator's verdict, k of k episodes.

The rule (``SolvableConfig``): the scripted demonstrator (:func:`make_demonstrator`: pushes
between junctions, the oracle and the fuzzy loop at each, image observations and vision poses,
exactly as it records GAIL's demonstrations) runs ``episodes`` episodes, reset with seeds
``seed, seed + 1, ...``; the phantom is solvable when every one reaches the target. The seeds
are fixed, so the verdict is a pure function of the phantom and the config; measuring the
expert's success on accepted phantoms must use other seeds (the benchmark does).

``cathlog phantom generate`` keeps a generated phantom only when it is solvable; the env's
own family draws (``family:renal``) do not run this check (it costs ~0.5-1 s a phantom, a
training episode's time), so the benchmark reports how often it would reject them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from cathlog.control.demonstrator import make_demonstrator
from cathlog.control.rollout import run_episode
from cathlog.errors import ConfigError
from cathlog.sim.env import BifurcationNavEnv
from cathlog.sim.phantom import Phantom


@dataclass(frozen=True)
class SolvableConfig:
    """The solvability rule: ``episodes`` of ``episodes`` demonstrator episodes succeed."""

    episodes: int = 2  # k of k (each episode resets the noise of slip, backlash, junctions)
    seed: int = 0  # episode i is reset with seed + i
    obs_mode: str = "image"  # the env's default: observations from the camera
    pose_source: str = "vision"  # the loop's and the oracle's poses from the image

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--check-episodes must be >= 1, got {self.episodes}")
        if self.seed < 0:
            raise ConfigError(f"solvability seed must be >= 0, got {self.seed}")


@dataclass(frozen=True)
class Verdict:
    """The demonstrator's episodes on one phantom."""

    solved: bool
    successes: int
    episodes: int
    failures: tuple[str, ...]  # per failed episode: "seed S: failure in vessel V"
    seconds: float  # wall time of the check (for the generation report; never recorded)


def check_solvable(phantom: Phantom, config: SolvableConfig | None = None) -> Verdict:
    """Run the demonstrator on ``phantom`` (see the module docstring)."""
    config = config or SolvableConfig()
    start = time.perf_counter()
    env = BifurcationNavEnv(phantom=phantom, obs_mode=config.obs_mode)
    wrapped, policy = make_demonstrator(env, pose_source=config.pose_source)
    successes, failures = 0, []
    for i in range(config.episodes):
        r = run_episode(wrapped, policy, i, config.seed + i)
        successes += r.success
        if not r.success:
            failures.append(f"seed {r.seed}: {r.failure} in {r.vessel}")
            break  # k of k: one failure decides
    env.close()
    solved = successes == config.episodes
    return Verdict(solved, successes, config.episodes, tuple(failures), time.perf_counter() - start)
