"""Autonomous evaluation: ``evaluate(config) -> EvalResult``, the final policy alone.

The checkpoint's policy acts deterministically (the mean action), with no expert in the loop,
in the training env stack (:func:`~cathlog.train.envs.make_train_env`: the same observation
mode and env settings as in training) on any phantom: the one it trained on or one it never
saw. Episode i is reset with seed ``config.seed + i``. Every episode is recorded with
``run = {kind: "eval", algorithm, phantom, train_phantom, seed: the training seed}``.

The output folder::

    eval-config.json     the EvalConfig and the training config it read from the checkpoint
    eval.mcap            every episode
    episodes.csv         one row per episode
    eval-summary.json    the figures; written last: the completion marker

This is the honest measure of what was learned: training-time success of the expert-in-the-
loop variants includes the expert's corrections.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cathlog.control.rollout import run_episode
from cathlog.errors import ConfigError
from cathlog.fileio import write_json_atomic
from cathlog.progress import progress
from cathlog.record import schema as s
from cathlog.record.session import run_phantom_file
from cathlog.record.writer import Recorder
from cathlog.sim.families import phantom_label
from cathlog.sim.phantom import parse_phantom
from cathlog.train.checkpoint import PHANTOM_MEMBER, checkpoint_phantom, load_checkpoint
from cathlog.train.config import EvalConfig, TrainConfig, train_config_from_dict
from cathlog.train.envs import make_train_env
from cathlog.train.run import EPISODES_FILE, _write_episodes, recording_options

RECORDING_FILE = "eval.mcap"
CONFIG_FILE = "eval-config.json"
SUMMARY_FILE = "eval-summary.json"  # the completion marker
PHANTOM_FILE = "phantom.json"  # the checkpoint's attached phantom, when it trained on a file
_OUTPUTS = (SUMMARY_FILE, EPISODES_FILE, RECORDING_FILE, CONFIG_FILE, PHANTOM_FILE)


@dataclass(frozen=True)
class EvalResult:
    out: Path
    algorithm: str
    phantom: str
    train_phantom: str
    train_seed: int
    seed: int  # the evaluation's base seed
    episodes: int
    successes: int
    success_rate: float
    mean_steps: float
    mean_sim_time_s: float
    wall_s: float

    def to_dict(self) -> dict[str, Any]:
        return {**self.__dict__, "out": str(self.out)}

    def line(self) -> str:
        return (
            f"eval {self.algorithm} (trained on {self.train_phantom}, seed {self.train_seed}) "
            f"on {self.phantom}: success {self.successes}/{self.episodes} "
            f"({self.success_rate:.1%}), mean steps {self.mean_steps:.2f}, mean time "
            f"{self.mean_sim_time_s:.1f} s -> {self.out / RECORDING_FILE}"
        )


class ModelPolicy:
    """An SB3 model acting deterministically, as a cathlog policy (``reset``/``act``)."""

    def __init__(self, model: Any):
        self.model = model

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, np.float32)


def training_config(info) -> TrainConfig:
    """The checkpoint's TrainConfig; a plain SB3 checkpoint gets the defaults of its learner."""
    if info.config:
        return train_config_from_dict(info.config)
    return TrainConfig(algo=info.learner)


def default_out(config: EvalConfig, checkpoint: Path, phantom: str) -> Path:
    """``<run>/eval/<phantom>-seed<S>`` for a checkpoint of a run folder, else under
    ``recordings/eval/``."""
    if config.out:
        return Path(config.out)
    name = f"{phantom_label(phantom)}-seed{config.seed}"
    if checkpoint.parent.name == "checkpoints":
        stem = "" if checkpoint.name == "final.zip" else f"-{checkpoint.stem}"
        return checkpoint.parent.parent / "eval" / f"{name}{stem}"
    return Path("recordings/eval") / checkpoint.stem / name


def write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, path)


def _prepare(out: Path, overwrite: bool) -> None:
    existing = [n for n in _OUTPUTS if (out / n).exists()]
    if existing and not overwrite:
        raise ConfigError(
            f"--out {str(out)!r} already holds an evaluation ({', '.join(existing)}); choose "
            "another --out or pass --overwrite"
        )
    for n in existing:
        if n != RECORDING_FILE:
            (out / n).unlink()
    out.mkdir(parents=True, exist_ok=True)


def evaluate(config: EvalConfig) -> EvalResult:
    """Run the checkpoint's policy alone for ``config.episodes`` episodes (module docstring)."""
    import torch

    torch.set_num_threads(1)
    start = time.monotonic()
    ckpt = load_checkpoint(config.checkpoint)
    train_config = training_config(ckpt.info)
    # the phantom: --phantom, else the checkpoint's by name or its attached file (a path inside
    # the checkpoint is never opened); every input is checked before anything is written
    phantom, attached = (config.phantom, None) if config.phantom else checkpoint_phantom(ckpt.info)
    out = default_out(config, ckpt.info.path, phantom)
    if attached is None:
        env_phantom, phantom_attachment = phantom, run_phantom_file(phantom)
    else:
        parse_phantom(attached, f"{ckpt.info.path}#{PHANTOM_MEMBER}")
    _prepare(out, config.overwrite)
    if attached is not None:
        write_text_atomic(out / PHANTOM_FILE, attached)
        env_phantom = str(out / PHANTOM_FILE)
        phantom_attachment = out / PHANTOM_FILE
    env_config = dataclasses.replace(train_config.env, phantom=env_phantom)
    full = {
        "eval": config.to_dict(),
        "checkpoint": str(ckpt.info.path),
        "train": train_config.to_dict(),
        "env": dataclasses.asdict(env_config),  # what `cathlog replay` rebuilds the env from
    }
    write_json_atomic(out / CONFIG_FILE, full)
    run = {
        s.KEY_RUN_KIND: "eval",
        s.KEY_RUN_ALGORITHM: ckpt.info.algorithm,
        s.KEY_RUN_POLICY: str(ckpt.info.path),
        s.KEY_RUN_PHANTOM: phantom,
        s.KEY_RUN_TRAIN_PHANTOM: train_config.phantom,
        s.KEY_RUN_SEED: train_config.seed,
        "eval_seed": config.seed,
        "checkpoint_episode": ckpt.info.episode,
    }
    recorder = Recorder(
        out / RECORDING_FILE,
        config=full,
        seed=train_config.seed,
        run=run,
        phantom=phantom_attachment,
        overwrite=config.overwrite,
        **recording_options(config.frames, config.frame_every),
    )
    policy = ModelPolicy(ckpt.model)
    rows = []
    bar = progress(
        total=config.episodes,
        desc=f"eval {ckpt.info.algorithm} on {phantom_label(phantom)}",
        unit="ep",
        disable=not config.progress,
    )
    with recorder, bar:
        env = make_train_env(
            train_config,
            recorder=recorder,
            env_config=env_config,
            expert=False,
            seed_of=lambda i: config.seed + i,
            limit=config.episodes,
            frame_every=config.frame_every,
        )
        for i in range(config.episodes):
            r = run_episode(env, policy, i, config.seed + i)
            rows.append(dataclasses.asdict(r))
            bar.update(1)
            bar.set_postfix(success=f"{np.mean([x['success'] for x in rows]):.2f}")
        env.close()
    _write_episodes(out / EPISODES_FILE, rows)
    success = [bool(r["success"]) for r in rows]
    result = EvalResult(
        out=out,
        algorithm=ckpt.info.algorithm,
        phantom=phantom,
        train_phantom=train_config.phantom,
        train_seed=train_config.seed,
        seed=config.seed,
        episodes=len(rows),
        successes=int(sum(success)),
        success_rate=float(np.mean(success)),
        mean_steps=float(np.mean([r["steps"] for r in rows])),
        mean_sim_time_s=float(np.mean([r["sim_time_s"] for r in rows])),
        wall_s=time.monotonic() - start,
    )
    write_json_atomic(out / SUMMARY_FILE, {"complete": True, **result.to_dict()})
    return result
