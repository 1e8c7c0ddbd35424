"""A short SAC probe: does the task still learn as it did? (SAC + expert corrections, image obs.)

Run: ``.venv/bin/python benchmarks/probe_sac.py [--phantom renal] [--episodes 150] [--seed 0]
[--eval 30]``.

Trains stable-baselines3's SAC ([64, 64] nets, ``learning_starts=100``) in the default env
(image observations) wrapped in :class:`~cathlog.control.eil.ExpertInTheLoop` with the env's
image-based junction detection (``info_junction``, what a learner with expert correction
sees), storing the executed action of corrected steps (a ``_store_transition`` override, as
``LIBRARY-FACTS.md`` says SB3 needs). Prints the success rate over the last 50 training
episodes and of the final policy alone (deterministic, no expert, ``--eval`` episodes), and the
wall time. One process, one torch thread. A probe to compare two versions of the code side by
side, not a benchmark of learning: seeds vary a lot.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from cathlog import constants as K
from cathlog.control import ExpertInTheLoop, info_junction
from cathlog.sim.env import BifurcationNavEnv


class ExecutedActionSAC(SAC):
    """SAC that stores the action the env executed (the expert's while it corrected)."""

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos):
        executed = [info.get(K.INFO_EXECUTED_ACTION) for info in infos]
        if all(a is not None for a in executed):
            buffer_action = np.asarray(executed, np.float32).reshape(buffer_action.shape)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phantom", default="renal")
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval", type=int, default=30)
    args = parser.parse_args()
    torch.set_num_threads(1)
    env = ExpertInTheLoop(BifurcationNavEnv(phantom=args.phantom), detect=info_junction)
    successes: list[bool] = []
    model = ExecutedActionSAC(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": [64, 64]},
        learning_starts=100,
        seed=args.seed,
        device="cpu",
    )
    start = time.perf_counter()

    class Stop(BaseCallback):
        """Counts finished episodes and their outcome; stops after ``--episodes``."""

        def _on_step(self) -> bool:
            info = self.locals["infos"][0]
            if self.locals["dones"][0]:
                successes.append(bool(info.get(K.INFO_IS_SUCCESS)))
            return len(successes) < args.episodes

    model.learn(total_timesteps=10**7, callback=Stop())
    train_s = time.perf_counter() - start
    plain = BifurcationNavEnv(phantom=args.phantom)
    wins = 0
    for i in range(args.eval):
        obs, _ = plain.reset(seed=10_000 + i)
        while True:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = plain.step(action)
            if terminated or truncated:
                wins += bool(info[K.INFO_IS_SUCCESS])
                break
    last = successes[-50:]
    print(
        f"{args.phantom} seed {args.seed}: {len(successes)} episodes ({model.num_timesteps} "
        f"steps) in {train_s:.0f} s; success last 50 training episodes {np.mean(last):.0%}; "
        f"final policy alone {wins}/{args.eval}"
    )


if __name__ == "__main__":
    main()
