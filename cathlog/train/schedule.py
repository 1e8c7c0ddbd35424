"""The hybrid reward's schedule (paper eq. 3 and 14-16) and the training clock it reads.

::

    alpha(t) = 1 / (1 + exp(-k (t - T/2)))
    w_SAC(t) = 1 - 0.5 alpha(t),   w_GAIL(t) = 0.5 alpha(t)
    R_t = w_SAC(t) r_env + w_GAIL(t) r_GAIL + eps,   eps ~ U(-delta, delta)

``t`` is the index of the episode being played (0-based) and ``T`` the run's episodes.
Algorithm 1 makes the first ``warmup`` episodes pure SAC: there ``R = r_env`` (no GAIL term,
no noise). The weights are those of the *current* episode for every transition of a batch,
since the reward is relabelled when the batch is drawn, not when it was stored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class TrainClock:
    """Where training is: the episode being played. One object, shared by the replay buffer
    (the reward weights), the expert gate (the correction start) and the callbacks."""

    episode: int = 0


@dataclass(frozen=True)
class RewardWeights:
    w_sac: float
    w_gail: float
    noise: float  # delta of the uniform noise (0 during the warm-up)


@dataclass(frozen=True)
class HybridSchedule:
    """alpha(t), w_SAC(t), w_GAIL(t) and eps for episode index t."""

    k: float = 0.04
    total_episodes: int = 300  # T
    warmup: int = 50  # episodes of pure SAC
    delta: float = 0.1

    def alpha(self, t: float) -> float:
        x = -self.k * (t - self.total_episodes / 2)
        # 1/(1+e^x) without overflow for large |x|
        if x > 0:
            return math.exp(-x) / (1.0 + math.exp(-x))
        return 1.0 / (1.0 + math.exp(x))

    def weights(self, t: int) -> RewardWeights:
        if t < self.warmup:
            return RewardWeights(1.0, 0.0, 0.0)
        a = self.alpha(t)
        return RewardWeights(1.0 - 0.5 * a, 0.5 * a, self.delta)
