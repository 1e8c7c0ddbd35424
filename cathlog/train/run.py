"""One training run: ``train(config) -> TrainResult``, everything written under ``config.out``.

The run folder (one per phantom, algorithm and seed)::

    train-config.json        the TrainConfig (written first)
    train.mcap               every episode: steps, corrections, fuzzy steps, summaries
    checkpoints/episode-00050.zip ... checkpoints/final.zip
    episodes.csv             one row per episode (outcome, return, interventions, D accuracy)
    summary.json             the run's figures; written last, atomically: the completion marker

A folder without ``summary.json`` is an unfinished run; ``train`` refuses to write into a
folder that holds one (finished or not) unless ``overwrite``. A run is a pure function of its
config (and the expert dataset it names): it uses no globals, sets one torch thread, and the
same config gives the same recording on the CPU, so runs can go to parallel processes.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cathlog import constants as K
from cathlog.control.eil import ExpertInTheLoop
from cathlog.errors import ConfigError
from cathlog.fileio import write_json_atomic
from cathlog.progress import progress
from cathlog.record import schema as s
from cathlog.record.session import run_phantom_file
from cathlog.record.wrapper import RecordEpisodes
from cathlog.record.writer import Recorder
from cathlog.train.checkpoint import FINAL_NAME, save_checkpoint
from cathlog.train.config import TrainConfig, frame_config
from cathlog.train.envs import TrainEpisodes, loop_config_sections, make_train_env
from cathlog.train.expert_data import ExpertData, load_expert_data
from cathlog.train.metrics import success_figures
from cathlog.train.schedule import HybridSchedule, TrainClock

CONFIG_FILE = "train-config.json"
RECORDING_FILE = "train.mcap"
EPISODES_FILE = "episodes.csv"
SUMMARY_FILE = "summary.json"  # the completion marker: written last
CHECKPOINT_DIR = "checkpoints"
EVAL_DIR = "eval"  # `cathlog eval` writes here by default; it goes with the run it evaluated
RESUME_DIR = "resume"  # the state saved on Ctrl-C (cathlog.train.resume)
RESUMED_GLOB = "train.resume-*.mcap"  # the recordings of resumed sessions
_OUTPUTS = (
    SUMMARY_FILE,
    EPISODES_FILE,
    CHECKPOINT_DIR,
    EVAL_DIR,
    RESUME_DIR,
    RECORDING_FILE,
    CONFIG_FILE,
)


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` returns (and writes to ``summary.json``)."""

    out: Path
    algorithm: str
    seed: int
    phantom: str
    episodes: int
    successes: int
    success_rate: float
    flanked_success_rate: float
    last50_success_rate: float
    converged_episode: int | None  # None: censored (never converged within the run)
    interventions: int
    timesteps: int
    wall_s: float  # wall-clock seconds of the run (display only; never in a recording)
    checkpoint: Path
    recording: Path

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        for key in ("out", "checkpoint", "recording"):
            d[key] = str(d[key])
        return d


def prepare_out(out: Path, overwrite: bool) -> Path:
    """Make the run folder; refuse one that holds a run (finished or not) unless ``overwrite``,
    in which case the old run's files go (the completion marker first)."""
    existing = [name for name in _OUTPUTS if (out / name).exists()]
    existing += sorted(p.name for p in out.glob(RESUMED_GLOB))
    if existing and not overwrite:
        state = "a finished run" if (out / SUMMARY_FILE).exists() else "an unfinished run"
        raise ConfigError(
            f"--out {str(out)!r} already holds {state} ({', '.join(existing)}); choose another "
            "--out or pass --overwrite to replace it"
        )
    for name in existing:
        path = out / name
        if path.is_dir():
            shutil.rmtree(path)
        elif name != RECORDING_FILE:  # the recorder replaces it safely itself
            path.unlink()
    out.mkdir(parents=True, exist_ok=True)
    return out


def _recorder(
    config: TrainConfig, out: Path, phantom: str, path: Path | None = None, resumed_at: int = -1
):
    run = {
        s.KEY_RUN_KIND: "train",
        s.KEY_RUN_ALGORITHM: config.algo,
        s.KEY_RUN_POLICY: config.algo,
        s.KEY_RUN_PHANTOM: config.phantom,
        s.KEY_RUN_TRAIN_PHANTOM: config.phantom,
        s.KEY_RUN_SEED: config.seed,
        "learner": config.spec.learner,
        "episodes": config.episodes,
        "expert": config.expert if config.spec.eil else "",
    }
    if resumed_at >= 0:  # a resumed session's file: where it continues
        run["resumed_at_episode"] = resumed_at
    return Recorder(
        path or out / RECORDING_FILE,
        # "env" and the expert loop's sections as `cathlog record` writes them, so that
        # `cathlog replay` rebuilds a training run's env and correction loop
        config={
            "train": config.to_dict(),
            "env": dataclasses.asdict(config.env),
            **loop_config_sections(config),
        },
        seed=config.seed,
        run=run,
        phantom=run_phantom_file(phantom),
        overwrite=config.overwrite,
        **recording_options(config.frames, config.frame_every),
    )


def recording_options(frames: str, frame_every: int) -> dict[str, Any]:
    """The Recorder's ``frames`` and chunk ``compression`` for ``--frames``/``--frame-every``:
    raw frames are nearly incompressible sensor noise (stored as they are); everything else,
    JPEG and the other compressed formats included, goes through zstd."""
    frames_config = frame_config(frames, frame_every)
    raw = frames_config.format == "raw" and frames_config.recorded
    return {"frames": frames_config, "compression": "none" if raw else "zstd"}


def build_model(config: TrainConfig, env, expert: ExpertData | None, clock: TrainClock):
    """The SB3 learner for ``config`` with cathlog's buffer, discriminator and warm start."""
    # torch and SB3 load when a run starts, not when the package is imported (start-up cost)
    import torch
    from stable_baselines3.common.noise import NormalActionNoise

    from cathlog.train.buffers import HybridReplayBuffer, RewardRelabel
    from cathlog.train.discriminator import Discriminator
    from cathlog.train.gail import GailTrainer
    from cathlog.train.hil import CathlogHilSAC, HilReplayBuffer, HilSettings
    from cathlog.train.learners import LEARNER_CLASSES, POLICY_CLASSES, TrainerParts

    spec = config.spec
    kwargs: dict[str, Any] = {
        "learning_rate": config.learning_rate,
        "buffer_size": config.buffer_size,
        "learning_starts": config.learning_starts,
        "batch_size": config.batch_size,
        "tau": config.tau,
        "gamma": config.gamma,
        "train_freq": 1,
        "gradient_steps": config.gradient_steps,
        "replay_buffer_class": HilReplayBuffer if spec.hil else HybridReplayBuffer,
        # False: the 20-step limit ends the episode for the critic (no bootstrap)
        "replay_buffer_kwargs": {"handle_timeout_termination": config.time_limit_bootstrap},
        "policy_kwargs": {"net_arch": list(config.net_arch)},
        "seed": config.seed,
        "device": config.device,
        "verbose": 0,
    }
    if spec.learner == "sac":
        kwargs["ent_coef"] = f"auto_{config.ent_coef_init:g}"
    if spec.learner == "td3" and config.td3_noise_std > 0:
        kwargs["action_noise"] = NormalActionNoise(np.zeros(2), np.full(2, config.td3_noise_std))
    policy: str | type = "MlpPolicy"
    if config.critic_layer_norm:  # otherwise SB3's own policy, as every run before it
        policy = POLICY_CLASSES[spec.learner]
        kwargs["policy_kwargs"]["critic_layer_norm"] = True
    model_class = CathlogHilSAC if spec.hil else LEARNER_CLASSES[spec.learner]
    model = model_class(policy, env, **kwargs)
    use_flat_adam(model)
    # SB3's own logger would make an empty folder in the temp dir for every run (configure()
    # with no folder); everything a run reports goes to its recording and episodes.csv
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))
    obs_dim = env.observation_space.shape[0]
    act_dim = env.action_space.shape[0]
    parts = TrainerParts(disc_updates=config.disc_updates, disc_every=config.disc_every)
    relabel = None
    if spec.gail:
        assert expert is not None
        disc = Discriminator(obs_dim, act_dim, tuple(config.disc_net_arch)).to(model.device)
        parts.gail = GailTrainer(
            disc,
            expert,
            learning_rate=config.disc_learning_rate,
            batch_size=config.disc_batch_size,
            grad_penalty=config.disc_grad_penalty,
            corrections_are_positive=spec.eil,
        )
        relabel = RewardRelabel(
            disc,
            schedule(config),
            clock,
            np.random.default_rng([config.seed, 1]),
            scale=config.gail_reward_scale,
        )
    model.cathlog_parts = parts
    mix = spec.pretrain and "rlpd" in config.pretrain
    model.replay_buffer.attach(
        relabel, expert if mix else None, config.expert_fraction if mix else 0.0
    )
    model.replay_buffer.reward_scale = config.reward_scale
    if spec.hil:
        model.hil = HilSettings(
            override_reward=config.hil_override_reward, bc_weight=config.hil_bc_weight
        )
        data = expert if "data" in config.hil_demo_source else None
        model.replay_buffer.attach_demos(config.hil_demo_fraction, data)
    torch.set_num_threads(1)
    return model


def use_flat_adam(model) -> None:
    """The learner's CPU optimizers as :class:`~cathlog.train.optim.FlatAdam`: torch's Adam bit
    for bit, its per-tensor loop as one update (a fifth of a [64, 64] gradient step)."""
    # torch loads when a run starts, not when the package is imported (start-up cost)
    from cathlog.train.optim import FlatAdam

    if model.device.type != "cpu":
        return  # torch's CUDA default (foreach) is kept as it is
    model.actor.optimizer = FlatAdam.like(model.actor.optimizer)
    model.critic.optimizer = FlatAdam.like(model.critic.optimizer)
    if getattr(model, "ent_coef_optimizer", None) is not None:
        model.ent_coef_optimizer = FlatAdam.like(model.ent_coef_optimizer)


def schedule(config: TrainConfig) -> HybridSchedule:
    return HybridSchedule(
        k=config.schedule_k,
        total_episodes=config.schedule_length,
        warmup=config.warmup_episodes,
        delta=config.reward_noise,
    )


class Interrupted(Exception):
    """A run stopped with Ctrl-C; its state to resume is in ``folder`` (None: nothing yet)."""

    def __init__(self, out: Path, episodes: int, folder: Path | None):
        self.out, self.episodes, self.folder = out, episodes, folder
        super().__init__(
            f"interrupted after {episodes} complete episodes; continue with `cathlog train "
            f"--resume {out}`"
            if folder is not None
            else "interrupted before the first episode ended: nothing to resume"
        )


def _find(env, cls):
    """The wrapper of type ``cls`` in ``env``'s stack (None when absent)."""
    while env is not None:
        if isinstance(env, cls):
            return env
        env = getattr(env, "env", None)
    return None


def train(
    config: TrainConfig,
    *,
    expert: ExpertData | None = None,
    resume: bool = False,
    callbacks: tuple = (),
) -> TrainResult:
    """Train one run and write it under ``config.out_dir`` (module docstring).

    ``expert``: expert transitions to use instead of loading ``config.expert_data`` (tests,
    or a caller that already holds them); by default they are read from the dataset.
    ``resume``: continue the interrupted run in ``config.out_dir`` at its next episode
    (:mod:`cathlog.train.resume`). ``callbacks``: more SB3 callbacks (a test's hook that
    interrupts after an episode). Ctrl-C (KeyboardInterrupt) saves the state at the last
    complete episode and raises :class:`Interrupted`.
    """
    # torch and SB3 load when a run starts, not when the package is imported (start-up cost)
    import torch
    from stable_baselines3.common.callbacks import CallbackList, StopTrainingOnMaxEpisodes

    # SB3 (through the resume callback) loads when a run starts (start-up cost of --help)
    from cathlog.train import resume as rs
    from cathlog.train.callbacks import EpisodeLog
    from cathlog.train.learners import behaviour_clone

    torch.set_num_threads(1)
    start = time.monotonic()
    spec = config.spec
    needs_data = spec.needs_expert_data or (spec.hil and "data" in config.hil_demo_source)
    if needs_data and expert is None:
        expert = load_expert_data(config.expert_data, K.obs_names(config.env.observation))
    saved = None
    if resume:
        out = config.out_dir
        if (out / SUMMARY_FILE).exists():
            raise ConfigError(f"--resume {str(out)!r}: the run is finished (it has {SUMMARY_FILE})")
        saved = rs.read_resume(out)
        recording = rs.next_recording(out)
    else:
        out = prepare_out(config.out_dir, config.overwrite)
        write_json_atomic(out / CONFIG_FILE, config.to_dict())
        recording = out / RECORDING_FILE
    done = saved.episodes if saved is not None else 0
    clock = TrainClock(episode=done)
    bar = progress(
        total=config.episodes,
        desc=f"train {config.algo} seed {config.seed}",
        unit="ep",
        disable=not config.progress,
    )
    if done:
        bar.update(done)
    recorder = _recorder(config, out, config.phantom, recording, done if resume else -1)
    if saved is not None:
        recorder.continue_clock(saved.state["clock_ns"])
    with recorder, bar:
        env = make_train_env(config, clock=clock, recorder=recorder)
        model = build_model(config, env, expert if needs_data else None, clock)
        parts = model.cathlog_parts
        disc = parts.gail.discriminator if parts.gail is not None else None

        def save(episode: int, name: str | None = None) -> Path:
            return save_checkpoint(
                model,
                out / CHECKPOINT_DIR / (name or f"episode-{episode:05d}.zip"),
                algorithm=config.algo,
                learner=spec.learner,
                episode=episode,
                config=config.to_dict(),
                discriminator=disc,
            )

        log = EpisodeLog(
            clock,
            schedule=schedule(config) if spec.gail else None,
            gail=parts.gail,
            bar=bar,
            checkpoint_every=config.checkpoint_every,
            save=save,
            total=config.episodes,
        )
        if saved is not None:
            log.rows.extend(saved.state["rows"])
            rs.restore(model, saved)
            _continue_counters(env, done)
        elif spec.pretrain and "bc" in config.pretrain:
            assert expert is not None
            behaviour_clone(model, expert, config.bc_steps, config.batch_size)
        point = rs.ResumePoint(log.rows, recorder, file_episodes_before=done)
        total = config.episodes * config.env.max_steps
        try:
            model.learn(
                total_timesteps=total - model.num_timesteps,
                reset_num_timesteps=saved is None,
                callback=CallbackList(
                    [log, point, StopTrainingOnMaxEpisodes(config.episodes - done), *callbacks]
                ),
            )
        except KeyboardInterrupt:
            snap = point.snapshot
            if snap is not None:
                folder = rs.write_resume(out, snap, model)
            else:  # nothing new since the session started: the state it resumed from stands
                folder = out / RESUME_DIR if saved is not None else None
            recorder.close()
            rs.keep_episodes(recorder.path, snap.file_episodes if snap is not None else 0)
            env.close()
            raise Interrupted(out, snap.episodes if snap is not None else done, folder) from None
        checkpoint = save(len(log.rows), FINAL_NAME)
        env.close()
    rows = log.rows
    _write_episodes(out / EPISODES_FILE, rows)
    figures = success_figures([r["success"] for r in rows])
    result = TrainResult(
        out=out,
        algorithm=config.algo,
        seed=config.seed,
        phantom=config.phantom,
        episodes=len(rows),
        successes=int(figures["successes"] or 0),
        success_rate=float(figures["success_rate"] or 0.0),
        flanked_success_rate=float(figures["flanked_success_rate"] or 0.0),
        last50_success_rate=float(figures["last50_success_rate"] or 0.0),
        converged_episode=figures["converged_episode"],  # type: ignore[arg-type]
        interventions=int(sum(r["interventions"] for r in rows)),
        timesteps=int(model.num_timesteps),
        wall_s=time.monotonic() - start,
        checkpoint=checkpoint,
        recording=out / RECORDING_FILE,
    )
    extra = {"expert": _expert_figures(env)} if spec.eil else {}
    write_json_atomic(out / SUMMARY_FILE, {"complete": True, **result.to_dict(), **extra})
    return result


def _continue_counters(env, done: int) -> None:
    """A resumed run's wrappers count on from ``done`` finished episodes: the next reset is
    episode ``done`` (its seed, its number in the recording and for the expert)."""

    _find(env, TrainEpisodes).started = done
    recording = _find(env, RecordEpisodes)
    if recording is not None:
        recording.episode = done - 1
    eil = _find(env, ExpertInTheLoop)
    if eil is not None:
        eil.episode = done - 1


def _expert_figures(env) -> dict[str, Any]:
    """Who designated the corrections of this session (summary.json's ``expert``)."""

    eil = _find(env, ExpertInTheLoop)
    if eil is None:
        return {}
    expert = eil.expert
    out: dict[str, Any] = {"name": expert.name}
    counts = getattr(expert, "counts", None)
    if counts is not None:  # the replay expert: matched and fallback, by reason
        out["replay"] = dict(counts)
    walls = getattr(expert, "decision_wall_s", None)
    if walls:
        out["decisions"] = len(walls)
        out["decision_wall_s_median"] = float(np.median(walls))
    return out


def _write_episodes(path: Path, rows: list[dict[str, Any]]) -> None:
    import pandas as pd

    pd.DataFrame(rows).to_csv(path, index=False)
