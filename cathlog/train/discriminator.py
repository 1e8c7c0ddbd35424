"""GAIL's discriminator D(s, a), the paper's r_GAIL = -log(1 - D(s, a)), and its training step.

D is a small MLP on the concatenated observation and action (the env's normalised action
space, which is also the policy's: SB3 stores actions scaled to [-1, 1] and the env's action
space is [-1, 1]). Its output is a logit; D = sigmoid(logit), so

    r_GAIL = -log(1 - sigmoid(logit)) = softplus(logit)

which is computed stably and never NaN. The logit is clipped at ``MAX_LOGIT`` (D <= 1 - 1e-4),
so one confident sample cannot dominate a batch's reward (r_GAIL <= 9.2).

Training (Ho & Ermon's objective, paper eq. 12, as a binary cross-entropy): expert (s, a) are
labelled 1, the policy's (s, a) from the replay buffer 0. As in Discriminator-Actor-Critic,
the policy samples come from the whole buffer (off-policy) and a gradient penalty keeps D
smooth; here the zero-centred penalty on the expert samples (R1, Mescheder et al. 2018),
which needs no interpolation. Accuracy is the mean of the expert and policy hit rates.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

MAX_LOGIT = 9.21  # log((1 - 1e-4) / 1e-4): D clipped at 1 - 1e-4


class Discriminator(nn.Module):
    """D(s, a) = sigmoid(MLP([s, a])): the probability that (s, a) is the expert's."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (64, 64)):
        super().__init__()
        layers: list[nn.Module] = []
        width = obs_dim + act_dim
        for size in hidden:
            layers += [nn.Linear(width, size), nn.Tanh()]
            width = size
        layers.append(nn.Linear(width, 1))
        self.net = nn.Sequential(*layers)
        self.obs_dim, self.act_dim = obs_dim, act_dim

    def logits(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """(B, obs_dim), (B, act_dim) -> (B, 1) logits of D."""
        return self.net(torch.cat([obs, act], dim=-1))

    def reward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """r_GAIL = -log(1 - D(s, a)) = softplus(logit), shape (B, 1), in [0, 9.2]."""
        return F.softplus(self.logits(obs, act).clamp(max=MAX_LOGIT))


@dataclass(frozen=True)
class DiscriminatorStats:
    loss: float
    accuracy: float  # (expert classified expert + policy classified policy) / 2
    expert_d: float  # mean D on the expert batch
    policy_d: float  # mean D on the policy batch


def discriminator_step(
    disc: Discriminator,
    optimizer: torch.optim.Optimizer,
    expert: tuple[torch.Tensor, torch.Tensor],
    policy: tuple[torch.Tensor, torch.Tensor],
    grad_penalty: float = 10.0,
) -> DiscriminatorStats:
    """One gradient step of D on an expert batch (label 1) and a policy batch (label 0)."""
    expert_obs, expert_act = expert
    policy_obs, policy_act = policy
    expert_in = torch.cat([expert_obs, expert_act], dim=-1).requires_grad_(grad_penalty > 0)
    expert_logits = disc.net(expert_in)
    policy_logits = disc.logits(policy_obs, policy_act)
    loss = F.binary_cross_entropy_with_logits(
        expert_logits, torch.ones_like(expert_logits)
    ) + F.binary_cross_entropy_with_logits(policy_logits, torch.zeros_like(policy_logits))
    if grad_penalty > 0:
        # R1: penalise |grad_x D| on the expert data so D cannot grow arbitrarily steep there
        (grad,) = torch.autograd.grad(expert_logits.sum(), expert_in, create_graph=True)
        loss = loss + grad_penalty * grad.pow(2).sum(dim=-1).mean()
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    with torch.no_grad():
        hits = (expert_logits > 0).float().mean() + (policy_logits < 0).float().mean()
        return DiscriminatorStats(
            loss=float(loss),
            accuracy=float(hits) / 2,
            expert_d=float(torch.sigmoid(expert_logits).mean()),
            policy_d=float(torch.sigmoid(policy_logits).mean()),
        )
