"""SB3's SAC and TD3 with cathlog's two overrides, and behaviour cloning for the warm start.

:class:`CathlogSAC` / :class:`CathlogTD3` are ``SAC`` / ``TD3`` with

* ``_store_transition`` storing ``info["executed_action"]`` instead of the policy's proposal.
  SB3 stores the action it sampled; with the expert in the loop the env executed the
  expert's net correction instead, and learning from the proposal would credit the policy's
  action with the expert's outcome. For policy steps the executed action is the proposal
  (the env only clips to [-1, 1], where SAC's and TD3's actions already lie).
* ``train`` giving the discriminator its updates (GAIL variants) just before the learner's
  gradient steps, so the rewards relabelled in those steps come from a fresh D.

Everything cathlog attaches lives in one attribute, ``cathlog_parts``, which is excluded
from SB3's save (SB3 would cloudpickle it into the checkpoint's ``data``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

from cathlog import constants as K
from cathlog.train.expert_data import ExpertData
from cathlog.train.gail import GailTrainer


@dataclass
class TrainerParts:
    """What a cathlog learner carries beside SB3's state."""

    gail: GailTrainer | None = None
    disc_updates: int = 1  # D steps per call of ``train``
    disc_every: int = 1  # D is updated at one call of ``train`` in this many
    train_calls: int = 0  # calls of ``train`` so far


class _CathlogLearner:
    """The overrides shared by SAC and TD3 (a mixin placed before the SB3 class)."""

    cathlog_parts: TrainerParts

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos):
        executed = [info.get(K.INFO_EXECUTED_ACTION) for info in infos]
        if any(a is not None for a in executed):
            buffer_action = np.array(buffer_action, copy=True)
            for i, a in enumerate(executed):
                if a is not None:
                    buffer_action[i] = np.asarray(a, buffer_action.dtype)
        super()._store_transition(  # type: ignore[misc]
            replay_buffer, buffer_action, new_obs, reward, dones, infos
        )

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        parts = getattr(self, "cathlog_parts", None)
        if parts is not None and parts.gail is not None:
            due = parts.train_calls % parts.disc_every == 0
            parts.train_calls += 1
            for _ in range(parts.disc_updates * gradient_steps if due else 0):
                parts.gail.update(self.replay_buffer)  # type: ignore[attr-defined]
        super().train(gradient_steps, batch_size)  # type: ignore[misc]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "cathlog_parts"]  # type: ignore[misc]


class CathlogSAC(_CathlogLearner, SAC):
    """SAC storing executed actions and training GAIL's discriminator beside it."""


class CathlogTD3(_CathlogLearner, TD3):
    """TD3 storing executed actions (the paper's TD3 has neither GAIL nor the expert)."""


LEARNER_CLASSES: dict[str, type] = {"sac": CathlogSAC, "td3": CathlogTD3}


class _NormedCritic:
    """SB3's policy with ``critic_layer_norm``: the critic's (and its target's) Q networks get a
    LayerNorm after every hidden linear layer, before the activation (RLPD, DroQ: what keeps
    many gradient steps per env step stable). False builds SB3's own networks unchanged; the
    actor is SB3's either way. A mixin placed before the SB3 policy class."""

    critic_layer_norm: bool

    def __init__(self, *args, critic_layer_norm: bool = False, **kwargs):
        self.critic_layer_norm = bool(critic_layer_norm)  # before SB3's _build reads it
        super().__init__(*args, **kwargs)  # type: ignore[call-arg]

    def make_critic(self, features_extractor=None):
        critic = super().make_critic(features_extractor)  # type: ignore[misc]
        if not self.critic_layer_norm:
            return critic
        first = critic.q_networks[0][0]  # the first Linear: features + action in
        kwargs = self.critic_kwargs  # type: ignore[attr-defined]
        for idx in range(critic.n_critics):
            layers = create_mlp(
                first.in_features,
                1,
                list(kwargs["net_arch"]),
                kwargs["activation_fn"],
                post_linear_modules=[nn.LayerNorm],
            )
            q_net = nn.Sequential(*layers).to(self.device)  # type: ignore[attr-defined]
            critic.add_module(f"qf{idx}", q_net)  # replaces SB3's qf{idx}
            critic.q_networks[idx] = q_net
        return critic

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        data["critic_layer_norm"] = self.critic_layer_norm
        return data


class CathlogSACPolicy(_NormedCritic, SACPolicy):
    """SB3's SAC policy, its critic optionally layer-normed (``TrainConfig.critic_layer_norm``)."""


class CathlogTD3Policy(_NormedCritic, TD3Policy):
    """SB3's TD3 policy, its critic optionally layer-normed (``TrainConfig.critic_layer_norm``)."""


# what a checkpoint's policy is rebuilt as (cathlog.train.checkpoint); with
# critic_layer_norm false each builds exactly SB3's own network
POLICY_CLASSES: dict[str, type] = {"sac": CathlogSACPolicy, "td3": CathlogTD3Policy}


def behaviour_clone(
    model: Any, expert: ExpertData, steps: int, batch_size: int = 256
) -> list[float]:
    """Fit the actor's deterministic action to the expert's (mean squared error), ``steps``
    gradient steps with the actor's own optimizer; returns the loss every 100 steps.

    The squashed mean (tanh) is fitted rather than the log-likelihood: demonstrations hit the
    action bounds (a full push is 1.0), where tanh's inverse, and so the likelihood, diverges.
    """
    actor = model.actor
    obs = torch.as_tensor(expert.observations, device=model.device)
    act = torch.as_tensor(np.clip(expert.actions, -1.0, 1.0), device=model.device)
    losses = []
    model.policy.set_training_mode(True)
    for step in range(steps):
        # numpy's global generator, which SB3's set_random_seed seeds
        idx = torch.as_tensor(
            np.random.randint(0, expert.size, size=batch_size),  # noqa: NPY002
            device=model.device,
        )
        if isinstance(model, SAC):
            pred = actor(obs[idx], deterministic=True)
        else:
            pred = actor(obs[idx])
        loss = F.mse_loss(pred, act[idx])
        actor.optimizer.zero_grad()
        loss.backward()
        actor.optimizer.step()
        if step % 100 == 0 or step == steps - 1:
            losses.append(float(loss.detach()))
    model.policy.set_training_mode(False)
    if isinstance(model, TD3):
        model.actor_target.load_state_dict(model.actor.state_dict())
    return losses
