"""``sac-hil``: SAC that learns from a selective expert's interventions and steers alone.

The paper's expert corrects every junction from episode 50 on, so its policy never acts at a
junction before it is evaluated alone (issue 19). ``sac-hil`` keeps the expert in the loop
but takes three mechanisms from the methods that learn policies which act alone afterwards
(``/work/shared/LEARNING-ANCHORS.md``):

* **a selective expert** (HG-DAgger, RLIF): at a junction the policy's proposal runs unless
  it would carry the tip into another way than the route's
  (:class:`cathlog.control.eil.WouldFail`, margin ``hil_gate_margin``); so the policy
  practises every junction it already gets right and the interventions fall as it learns;
* **the overridden proposal is labelled** (RLIF: the step that drew an intervention is
  penalised): beside the expert's transition, the buffer stores ``(s, a_proposed,
  hil_override_reward, terminal)``, so the critic learns that the action the expert
  stopped is bad, not only that the expert's is good;
* **a second buffer of intervention transitions with symmetric sampling** (HIL-SERL, RLPD):
  ``hil_demo_fraction`` of every batch comes from the expert's transitions (the online
  interventions; with ``hil_demo_source = "interventions+data"`` also the expert dataset),
  and a **Q-filtered behaviour-cloning** term (``hil_bc_weight``) pulls the actor's
  deterministic action towards the expert's where the critic rates the expert's higher
  (AWAC / Nair et al.'s Q filter), one actor step per ``train`` call.

Everything here subclasses SB3 at its hooks (``_store_transition``, ``train``, the buffer's
``sample``); nothing of SB3 is copied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from cathlog import constants as K
from cathlog.control.policies import (
    HeuristicPolicy,
    junction_margin,
    junctions_ahead,
    route_exit_mm,
)
from cathlog.train.buffers import HybridReplayBuffer
from cathlog.train.expert_data import ExpertData
from cathlog.train.learners import CathlogSAC


@dataclass
class HilSettings:
    """What ``sac-hil`` adds to the learner (TrainConfig's ``hil_*`` fields)."""

    override_reward: float | None = -150.0  # None: the overridden proposal is not stored
    bc_weight: float = 1.0  # 0: no behaviour-cloning term
    bc_batch: int = 128


class HilReplayBuffer(HybridReplayBuffer):
    """HybridReplayBuffer whose batches draw ``demo_fraction`` from the expert's transitions:
    the interventions stored online (flag ``is_intervention``) and, optionally, an expert
    dataset; while there is none, the whole batch is the online buffer's."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.demo_fraction = 0.0
        self.demo_data: ExpertData | None = None

    def attach_demos(self, fraction: float, data: ExpertData | None = None) -> None:
        self.demo_fraction, self.demo_data = fraction, data

    def demo_count(self) -> int:
        n_data = self.demo_data.size if self.demo_data is not None else 0
        return self.count(True) + n_data

    def sample(self, batch_size: int, env=None) -> ReplayBufferSamples:
        n_demo = round(batch_size * self.demo_fraction) if self.demo_count() else 0
        online = super().sample(batch_size - n_demo, env=env)
        if n_demo == 0:
            return online
        demos = self.sample_demos(n_demo)
        return ReplayBufferSamples(
            *(torch.cat([a, b]) for a, b in zip(online[:5], demos[:5], strict=True))
        )

    def sample_demos(self, n: int) -> ReplayBufferSamples:
        """``n`` transitions drawn uniformly from the online interventions and the dataset."""
        n_online = self.count(True)
        n_data = self.demo_data.size if self.demo_data is not None else 0
        # numpy's global generator, as SB3's own sampling: set_random_seed seeds it
        pick = np.random.randint(0, n_online + n_data, size=n)  # noqa: NPY002
        k = int((pick < n_online).sum())
        parts = []
        if k:
            size = self.filled()
            flat = np.flatnonzero(self.interventions[:size].ravel())
            rows = flat[np.random.randint(0, len(flat), size=k)] // self.n_envs  # noqa: NPY002
            parts.append(self._get_samples(rows))
        if n - k:
            idx = pick[pick >= n_online] - n_online
            parts.append(self._relabelled(self._expert_samples_from(idx)))
        if len(parts) == 1:
            return parts[0]
        return ReplayBufferSamples(
            *(torch.cat([a, b]) for a, b in zip(parts[0][:5], parts[1][:5], strict=True))
        )

    def _expert_samples_from(self, idx: np.ndarray) -> ReplayBufferSamples:
        saved, self.expert = self.expert, self.demo_data
        try:
            return self._expert_samples(idx)
        finally:
            self.expert = saved


class CathlogHilSAC(CathlogSAC):
    """CathlogSAC that stores the overridden proposal and adds a Q-filtered BC step."""

    hil: HilSettings

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos):
        settings = getattr(self, "hil", None)
        if settings is not None and settings.override_reward is not None:
            for i, info in enumerate(infos):
                if info.get(K.INFO_IS_INTERVENTION) and K.INFO_POLICY_ACTION in info:
                    # RLIF: the proposal the expert stopped ends the "episode" it would have
                    # led to, with the penalty of a failure
                    obs = np.asarray(self._last_obs)[i : i + 1]
                    proposal = np.asarray(info[K.INFO_POLICY_ACTION], np.float32)[None]
                    replay_buffer.add(
                        obs,
                        obs,
                        np.clip(proposal, -1.0, 1.0),
                        np.array([settings.override_reward], np.float32),
                        np.array([True]),
                        [{K.INFO_IS_INTERVENTION: False}],
                    )
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        super().train(gradient_steps, batch_size)
        settings = getattr(self, "hil", None)
        if settings is None or settings.bc_weight <= 0:
            return
        buffer = self.replay_buffer
        if not isinstance(buffer, HilReplayBuffer) or buffer.count(True) == 0:
            return
        q_filtered_bc_step(self, buffer.sample_demos(settings.bc_batch), settings.bc_weight)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "hil"]


def q_filtered_bc_step(model: Any, demos: ReplayBufferSamples, weight: float) -> float:
    """One actor step on ``weight`` x mean(mask * |mu(s) - a_e|^2), mask = 1 where the critic
    rates the expert's action at least as high as the actor's own; returns the loss."""
    actor, critic = model.actor, model.critic
    obs, act = demos.observations, demos.actions
    mu = actor(obs, deterministic=True)
    with torch.no_grad():
        q_expert = torch.min(torch.cat(critic(obs, act), dim=1), dim=1).values
        q_policy = torch.min(torch.cat(critic(obs, mu.detach()), dim=1), dim=1).values
        mask = (q_expert >= q_policy).float()
    loss = weight * (mask * ((mu - act) ** 2).sum(dim=1)).mean()
    actor.optimizer.zero_grad()
    loss.backward()
    actor.optimizer.step()
    return float(loss.detach())


# --- the selective expert that takes single steps -------------------------------------------


def proposal_fails(base, action: np.ndarray, margin: float = 0.05) -> str:
    """Why the policy's proposed step would fail ("" when it would not), judged with the
    simulator's own noise-free rules (the expert is privileged, as the scripted oracle):

    * ``"junction"``: after the rotation (through the backlash), the push carries the tip
      across a junction where the route's way does not win by ``margin``
      (:func:`~cathlog.control.policies.junction_margin`; every junction the push reaches);
    * ``"overshoot"``: in the target vessel, the push carries the tip past the target's
      tolerance window;
    * ``"deeper"``: it pushes on in a vessel off the route, or past the point where the
      route leaves the tip's vessel (the way back only gets longer).
    """

    sim, c, phantom = base.sim, base.config, base.phantom
    a = np.clip(np.asarray(action, dtype=float).reshape(-1), -1.0, 1.0)
    push = float(a[0]) * c.max_translation_mm * sim.config.slip_factor
    vessel, arc = sim.tip_vessel, sim.tip_arc
    if push <= 0.0:
        return ""
    if vessel not in phantom.route():
        return "deeper"
    exit_arc = route_exit_mm(base)
    if exit_arc is not None and arc > exit_arc:
        return "deeper"
    _, tip = sim.preview_rotation(math.radians(float(a[1]) * c.max_rotation_deg))
    for b, enter in junctions_ahead(base, vessel, arc, arc + push):
        if junction_margin(base, b, enter, tip) < margin:
            return "junction"
    target = phantom.target
    if vessel == target.vessel and arc + push > target.arc_mm + target.tolerance_mm:
        return "overshoot"
    return ""


class SelectiveTakeover(gym.Wrapper):
    """A selective expert acting in the policy's own action space (HG-DAgger, HIL-SERL's
    teleoperated interventions): from episode ``start`` (read from the shared clock), a
    proposed step that :func:`proposal_fails` is replaced by the step of ``expert`` (default
    :class:`~cathlog.control.policies.HeuristicPolicy`, privileged, 100 % on the built-in
    phantoms); every other step is the policy's.

    Unlike the paper's fuzzy correction (many moves summarised as one net action, which the
    policy cannot reproduce in one step: the tip follows a rotation only partly, through the
    backlash), the expert's step is an action the policy can take itself, so the intervention
    transitions are the policy's own kind and behaviour cloning on them is consistent.

    The info of a step carries ``is_intervention``, ``policy_action`` (the proposal),
    ``source`` ("expert" or "policy") and, when it intervened, ``takeover`` (why).
    """

    def __init__(
        self,
        env: gym.Env,
        clock: Any,
        start: int = 0,
        margin: float = 0.05,
        expert: Any = None,
        *,
        practice: float = 0.0,
        alone: float = 0.0,
        alone_from: int = 0,
        seed: int = 0,
    ):
        super().__init__(env)

        self.clock, self.start, self.margin = clock, start, margin
        self.expert = expert or HeuristicPolicy(env)
        self.practice, self.seed = practice, seed
        self.alone, self.alone_from = alone, alone_from
        self._draws: dict[int, float] = {}  # salt -> this episode's draw
        self._episode = -1

    def _draw(self, episode: int, salt: int) -> float:
        """A uniform draw of ``episode`` from a generator seeded with (seed, episode, salt): a
        run stays a pure function of its config, and a resumed one too; computed once per
        episode and salt."""
        if episode != self._episode:
            self._episode, self._draws = episode, {}
        if salt not in self._draws:
            self._draws[salt] = np.random.default_rng([self.seed, episode, salt]).random()
        return self._draws[salt]

    def leaves_alone(self, episode: int) -> bool:
        """Whether ``episode`` is one the policy plays alone (the expert watches nothing, as in
        the evaluation): from episode ``alone_from`` on, a share ``alone`` of the episodes."""
        if self.alone <= 0.0 or episode < self.alone_from:
            return False
        return self._draw(episode, 0xA10E) < self.alone

    def watches_junctions(self, episode: int) -> bool:
        """Whether the expert stops a wrong junction crossing in ``episode``: in a share
        ``practice`` of the episodes it does not (drawn per episode, :meth:`_draw`), so the
        policy enters a wrong way and the expert shows the way back ("deeper" is still
        stopped: the expert's step pulls back)."""
        if self.practice <= 0.0:
            return True
        return self._draw(episode, 0x4A11) >= self.practice

    def reset(self, **kwargs):
        self.expert.reset()
        return self.env.reset(**kwargs)

    def step(self, action):
        proposal = np.asarray(action, dtype=np.float32).copy()
        why = ""
        episode = self.clock.episode
        if episode >= self.start and not self.leaves_alone(episode):
            why = proposal_fails(self.env.unwrapped, proposal, self.margin)
            if why == "junction" and not self.watches_junctions(episode):
                why = ""
        executed = self.expert.act(None) if why else proposal
        obs, reward, terminated, truncated, info = self.env.step(executed)
        info[K.INFO_IS_INTERVENTION] = bool(why)
        info[K.INFO_POLICY_ACTION] = proposal
        info[K.INFO_SOURCE] = K.SOURCE_EXPERT if why else K.SOURCE_POLICY
        if why:
            info["takeover"] = why
        return obs, reward, terminated, truncated, info
