"""The SB3 callback of a training run: the episode clock, the per-episode log, the progress
bar and the periodic checkpoints.

At the end of every episode it advances the shared :class:`TrainClock` (which moves the reward
schedule and opens the expert's gate at ``correction_start``), appends one row to
:attr:`EpisodeLog.rows` (outcome, return, interventions, the schedule's weights, the
discriminator's accuracy over the episode), updates the progress display and, every
``checkpoint_every`` episodes, writes a checkpoint.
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

    def _on_step(self) -> bool:
        info = self.locals["infos"][0]
        self._interventions += bool(info.get(K.INFO_IS_INTERVENTION, False))
        self._env_return += float(self.locals["rewards"][0])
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
