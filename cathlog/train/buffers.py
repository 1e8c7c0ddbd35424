"""The replay buffer: SB3's, plus intervention flags, sample-time rewards and expert batches.

:class:`HybridReplayBuffer` subclasses ``stable_baselines3``'s ``ReplayBuffer`` at its two
extension points:

* ``add`` also stores ``info["is_intervention"]`` per transition, so the discriminator can
  take the expert's corrections as positives and the policy's own steps as negatives;
* ``_get_samples`` (both SB3 sampling paths go through it) relabels the rewards of the batch
  with the *current* discriminator and schedule (:class:`RewardRelabel`): the buffer stores
  the env reward r_env only, and R = w_SAC r_env + w_GAIL r_GAIL + eps is computed when a batch
  is drawn, as Discriminator-Actor-Critic does, so no reward in a batch is ever stale. This
  needs one-step transitions: SB3's ``n_steps > 1`` buffer sums stored rewards, so cathlog
  keeps ``n_steps = 1``.

``sample`` can also draw a fixed share of every batch from the expert dataset (RLPD's
symmetric sampling, ``sac-eil-gail-pre``); those transitions are relabelled the same way.

The extras are attached after SB3 built the buffer (:meth:`attach`), not passed as
``replay_buffer_kwargs``, which SB3 would pickle into every checkpoint.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from cathlog import constants as K
from cathlog.train.discriminator import Discriminator
from cathlog.train.expert_data import ExpertData
from cathlog.train.schedule import HybridSchedule, TrainClock


class RewardRelabel:
    """R = w_SAC(t) r_env + w_GAIL(t) scale r_GAIL(s, a) + eps, t = the clock's episode."""

    def __init__(
        self,
        discriminator: Discriminator,
        schedule: HybridSchedule,
        clock: TrainClock,
        rng: np.random.Generator,
        scale: float = 1.0,
    ):
        self.discriminator, self.schedule, self.clock = discriminator, schedule, clock
        self.rng, self.scale = rng, scale

    def __call__(self, obs: torch.Tensor, act: torch.Tensor, r_env: torch.Tensor) -> torch.Tensor:
        w = self.schedule.weights(self.clock.episode)
        if w.w_gail == 0.0 and w.noise == 0.0:
            return r_env  # the warm-up: pure SAC
        with torch.no_grad():
            r_gail = self.scale * self.discriminator.reward(obs, act)
        eps = self.rng.uniform(-w.noise, w.noise, size=tuple(r_env.shape))
        noise = torch.as_tensor(eps, dtype=r_env.dtype, device=r_env.device)
        return w.w_sac * r_env + w.w_gail * r_gail + noise


class HybridReplayBuffer(ReplayBuffer):
    """SB3's ReplayBuffer with intervention flags, sample-time rewards and expert batches."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.interventions = np.zeros((self.buffer_size, self.n_envs), dtype=bool)
        self.relabel: RewardRelabel | None = None
        self.expert: ExpertData | None = None
        self.expert_fraction = 0.0
        self.reward_scale = 1.0  # TrainConfig.reward_scale, applied after the relabelling

    def attach(
        self,
        relabel: RewardRelabel | None = None,
        expert: ExpertData | None = None,
        expert_fraction: float = 0.0,
    ) -> None:
        """Switch on reward relabelling and/or mixing ``expert_fraction`` of every batch from
        ``expert``."""
        self.relabel = relabel
        self.expert = expert
        self.expert_fraction = expert_fraction if expert is not None else 0.0

    # --- storing --------------------------------------------------------------------------
    def add(self, obs, next_obs, action, reward, done, infos: list[dict[str, Any]]) -> None:
        self.interventions[self.pos] = [
            bool(info.get(K.INFO_IS_INTERVENTION, False)) for info in infos
        ]
        super().add(obs, next_obs, action, reward, done, infos)

    # --- sampling -------------------------------------------------------------------------
    def sample(self, batch_size: int, env=None) -> ReplayBufferSamples:
        n_expert = round(batch_size * self.expert_fraction) if self.expert is not None else 0
        online = super().sample(batch_size - n_expert, env=env)
        if n_expert == 0:
            return online
        assert self.expert is not None
        # numpy's global generator, as SB3's own sampling: set_random_seed seeds it
        idx = np.random.randint(0, self.expert.size, size=n_expert)  # noqa: NPY002
        offline = self._relabelled(self._expert_samples(idx))
        return ReplayBufferSamples(
            *(torch.cat([a, b]) for a, b in zip(online[:5], offline[:5], strict=True))
        )

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> ReplayBufferSamples:
        return self._relabelled(super()._get_samples(batch_inds, env=env))

    def _relabelled(self, samples: ReplayBufferSamples) -> ReplayBufferSamples:
        if self.relabel is None and self.reward_scale == 1.0:
            return samples
        rewards = samples.rewards
        if self.relabel is not None:
            rewards = self.relabel(samples.observations, samples.actions, rewards)
        if self.reward_scale != 1.0:
            rewards = rewards * self.reward_scale
        # _replace keeps the n-step ``discounts`` field (None here: n_steps = 1)
        return samples._replace(rewards=rewards)

    def _expert_samples(self, idx: np.ndarray) -> ReplayBufferSamples:
        e = self.expert
        assert e is not None
        data = (
            e.observations[idx],
            e.actions[idx],
            e.next_observations[idx],
            e.dones[idx].reshape(-1, 1),
            e.rewards[idx].reshape(-1, 1),
        )
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))

    # --- for the discriminator --------------------------------------------------------------
    def filled(self) -> int:
        return self.buffer_size if self.full else self.pos

    def sample_pairs(self, n: int, interventions: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """(obs, actions) of ``n`` stored transitions that were (or were not) expert
        corrections; empty tensors when there is none."""
        size = self.filled()
        flat = np.flatnonzero(self.interventions[:size].ravel() == interventions)
        if len(flat) == 0:
            empty = np.zeros((0, *self.obs_shape), np.float32)
            return self.to_torch(empty), self.to_torch(np.zeros((0, self.action_dim), np.float32))
        pick = flat[np.random.randint(0, len(flat), size=n)]  # noqa: NPY002 (as SB3's)
        rows, envs = np.divmod(pick, self.n_envs)
        return (
            self.to_torch(self.observations[rows, envs]),
            self.to_torch(self.actions[rows, envs]),
        )

    def count(self, interventions: bool) -> int:
        return int((self.interventions[: self.filled()] == interventions).sum())
