"""Training the discriminator off-policy: expert positives, policy negatives from the buffer.

Positives are the expert dataset's (s, a) and, for the expert-in-the-loop variants, the
corrections stored in the replay buffer (they are the expert's actions too, executed in the
learner's own states); negatives are the buffer's policy steps. Each update draws one batch
of each; positives are drawn uniformly from the union, so the buffer's corrections count in
proportion to how many there are.
"""

from __future__ import annotations

import numpy as np
import torch

from cathlog.train.buffers import HybridReplayBuffer
from cathlog.train.discriminator import Discriminator, DiscriminatorStats, discriminator_step
from cathlog.train.expert_data import ExpertData
from cathlog.train.optim import FlatAdam


class GailTrainer:
    """Owns D and its optimizer; :meth:`update` is one D step; :attr:`recent` the last stats."""

    def __init__(
        self,
        discriminator: Discriminator,
        expert: ExpertData,
        *,
        learning_rate: float = 3e-4,
        batch_size: int = 128,
        grad_penalty: float = 10.0,
        corrections_are_positive: bool = False,
    ):
        self.discriminator = discriminator
        # torch's Adam bit for bit, cheaper per step on the CPU (cathlog.train.optim)
        self.optimizer = FlatAdam(discriminator.parameters(), lr=learning_rate)
        self.expert = expert
        self.batch_size = batch_size
        self.grad_penalty = grad_penalty
        self.corrections_are_positive = corrections_are_positive
        # on D's device (the learner's), where the buffer's samples come from too
        device = next(discriminator.parameters()).device
        self._expert_obs = torch.as_tensor(expert.observations, device=device)
        self._expert_act = torch.as_tensor(expert.actions, device=device)
        self.updates = 0
        self.recent: list[DiscriminatorStats] = []  # since the last :meth:`drain`

    def update(self, buffer: HybridReplayBuffer) -> DiscriminatorStats | None:
        """One D step; None while the buffer holds no policy step yet."""
        n = self.batch_size
        policy = buffer.sample_pairs(n, interventions=False)
        if len(policy[0]) == 0:
            return None
        positives = self._positives(buffer, n)
        stats = discriminator_step(
            self.discriminator, self.optimizer, positives, policy, self.grad_penalty
        )
        self.updates += 1
        self.recent.append(stats)
        return stats

    def _positives(self, buffer: HybridReplayBuffer, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        n_data = self.expert.size
        n_corr = buffer.count(True) if self.corrections_are_positive else 0
        # numpy's global generator, as SB3's batch sampling: one seed fixes the run
        pick = np.random.randint(0, n_data + n_corr, size=n)  # noqa: NPY002
        from_data = pick[pick < n_data]
        obs, act = self._expert_obs[from_data], self._expert_act[from_data]
        k = int((pick >= n_data).sum())
        if k:
            c_obs, c_act = buffer.sample_pairs(k, interventions=True)
            obs, act = torch.cat([obs, c_obs]), torch.cat([act, c_act])
        return obs, act

    def drain(self) -> dict[str, float]:
        """Mean stats since the last call (for the per-episode log); {} when none."""
        if not self.recent:
            return {}
        out = {
            "disc_accuracy": float(np.mean([s.accuracy for s in self.recent])),
            "disc_loss": float(np.mean([s.loss for s in self.recent])),
            "disc_expert_d": float(np.mean([s.expert_d for s in self.recent])),
            "disc_policy_d": float(np.mean([s.policy_d for s in self.recent])),
        }
        self.recent = []
        return out
