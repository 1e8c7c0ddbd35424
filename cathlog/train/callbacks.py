"""The SB3 callback of a training run: the episode clock, the per-episode log, the progress
bar and the periodic checkpoints.

At the end of every episode it advances the shared :class:`TrainClock` (which moves the reward
schedule and opens the expert's gate at ``correction_start``), appends one row to
:attr:`EpisodeLog.rows` (outcome, return, interventions, the schedule's weights, the
discriminator's accuracy over the episode, and how the learner behaves: see
:class:`LearnerProbe`), updates the progress display and, every ``checkpoint_every`` episodes,
writes a checkpoint.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from cathlog import constants as K
from cathlog import testpoint
from cathlog.train.gail import GailTrainer
from cathlog.train.schedule import HybridSchedule, TrainClock


class LearnerProbe:
    """What the learner thinks of the episode just played, for the per-episode log.

    * ``q_start``: the critics' value (min over the twin critics, as SAC's and TD3's targets)
      of the episode's first state and executed action, with the critics at the episode's end;
      ``mc_return``: the discounted env return the episode actually earned from there
      (sum of gamma^t r_t). Their gap is the critic's over- or under-estimation;
    * ``q_mean``: the mean of the same value over the episode's steps;
    * ``ent_coef``: SAC's entropy coefficient at the episode's end (TD3: absent);
    * ``critic_loss``, ``actor_loss``: the means of SB3's own per-``train`` call losses over
      the episode (SB3 records them in its logger after each gradient step batch).

    Reads only: it evaluates the critics under ``no_grad`` and draws no random number, so a
    run's learning is the same with or without it.
    """

    LOSSES = ("train/critic_loss", "train/actor_loss")

    def __init__(self, gamma: float):
        self.gamma = gamma
        self._obs: list[np.ndarray] = []
        self._act: list[np.ndarray] = []
        self._rewards: list[float] = []
        self._losses: dict[str, list[float]] = {k: [] for k in self.LOSSES}
        self._n_updates = -1

    def step(self, model: Any, obs: np.ndarray, action: np.ndarray, reward: float) -> None:
        self._obs.append(np.asarray(obs, np.float32).reshape(-1))
        self._act.append(np.asarray(action, np.float32).reshape(-1))
        self._rewards.append(float(reward))
        values = model.logger.name_to_value
        n = values.get("train/n_updates")
        if n is not None and n != self._n_updates:  # a fresh train() call since the last step
            self._n_updates = n
            for key in self.LOSSES:
                if key in values:
                    self._losses[key].append(float(values[key]))

    def drain(self, model: Any) -> dict[str, float]:
        import torch

        out: dict[str, float] = {}
        if self._obs:
            obs = torch.as_tensor(np.stack(self._obs))
            act = torch.as_tensor(np.stack(self._act))
            with torch.no_grad():
                q = torch.min(torch.cat(model.critic(obs, act), dim=1), dim=1).values
            discounts = self.gamma ** np.arange(len(self._rewards))
            out.update(
                q_start=float(q[0]),
                q_mean=float(q.mean()),
                mc_return=float(np.dot(discounts, self._rewards)),
            )
        log_ent = getattr(model, "log_ent_coef", None)
        if log_ent is not None:
            out["ent_coef"] = float(torch.exp(log_ent.detach()).item())
        elif isinstance(getattr(model, "ent_coef_tensor", None), torch.Tensor):
            out["ent_coef"] = float(model.ent_coef_tensor.item())
        for key, vals in self._losses.items():
            if vals:
                out[key.split("/", 1)[1]] = float(np.mean(vals))
        self._obs, self._act, self._rewards = [], [], []
        self._losses = {k: [] for k in self.LOSSES}
        return out


class EpisodeLog(BaseCallback):
    """Per-episode bookkeeping (single env)."""

    def __init__(
        self,
        clock: TrainClock,
        *,
        schedule: HybridSchedule | None = None,
        gail: GailTrainer | None = None,
        bar: Any = None,
        checkpoint_every: int = 0,
        save: Callable[[int], None] | None = None,
        total: int = 0,
    ):
        super().__init__()
        self.clock, self.schedule, self.gail, self.bar = clock, schedule, gail, bar
        self.checkpoint_every, self.save, self.total = checkpoint_every, save, total
        self.rows: list[dict[str, Any]] = []
        self._interventions = 0
        self._env_return = 0.0
        self.probe: LearnerProbe | None = None

    def _init_callback(self) -> None:
        self.probe = LearnerProbe(float(self.model.gamma))

    def _on_step(self) -> bool:
        info = self.locals["infos"][0]
        self._interventions += bool(info.get(K.INFO_IS_INTERVENTION, False))
        self._env_return += float(self.locals["rewards"][0])
        if self.probe is not None:
            # SB3 calls the callback before it stores the transition: _last_obs is still the
            # state the step started from; the executed action is what the buffer will hold
            executed = info.get(K.INFO_EXECUTED_ACTION, self.locals["actions"][0])
            self.probe.step(
                self.model, self.model._last_obs[0], executed, self.locals["rewards"][0]
            )
        if self.locals["dones"][0]:
            self._end_episode(info)
        return True

    def _end_episode(self, info: dict[str, Any]) -> None:
        t = self.clock.episode
        row: dict[str, Any] = {
            "episode": t,
            "success": bool(info.get(K.INFO_IS_SUCCESS, False)),
            "steps": int(info.get("step", 0)),
            "env_return": self._env_return,
            "interventions": self._interventions,
            "failure": str(info.get(K.INFO_FAILURE, "")),
            "sim_time_s": float(info.get(K.INFO_SIM_TIME_S, 0.0)),
            "timesteps": int(self.num_timesteps),
        }
        if self.schedule is not None:
            w = self.schedule.weights(t)
            row.update(w_sac=w.w_sac, w_gail=w.w_gail)
        if self.gail is not None:
            row.update(self.gail.drain())
        if self.probe is not None:
            row.update(self.probe.drain(self.model))
        self.rows.append(row)
        testpoint.reached("train.episode-ended")  # a test kills a training run here
        self._interventions, self._env_return = 0, 0.0
        self.clock.episode = t + 1
        if self.bar is not None:
            done = [r["success"] for r in self.rows]
            self.bar.update(1)
            total = sum(r["interventions"] for r in self.rows)
            shown = {
                "success": f"{np.mean(done):.2f}",
                "last20": f"{np.mean(done[-20:]):.2f}",
                # this episode's corrections / all so far
                "interventions": f"{row['interventions']}/{total}",
                "reward": f"{row['env_return']:.1f}",
            }
            if "disc_accuracy" in row:
                shown["D_acc"] = f"{row['disc_accuracy']:.2f}"
            self.bar.set_postfix(shown)
        every = self.checkpoint_every
        if self.save is not None and every and (t + 1) % every == 0 and t + 1 < self.total:
            self.save(t + 1)
