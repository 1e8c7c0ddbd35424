"""Each of the seven configurations trains, records every episode and checkpoints; runs repeat."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from cathlog.errors import ConfigError
from cathlog.record.reader import read_episodes, read_info, read_steps
from cathlog.train import ALGORITHMS, train
from cathlog.train.checkpoint import load_checkpoint
from tests.train.conftest import TINY_ENV, tiny_config


@pytest.mark.parametrize("algo", list(ALGORITHMS))
def test_each_configuration_trains_records_and_checkpoints(tmp_path, expert, algo):
    config = tiny_config(tmp_path, algo)
    result = train(config, expert=expert)

    out = result.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["algorithm"] == algo and summary["episodes"] == 6
    # every episode is in the recording, and nothing of an episode that never ran
    episodes = read_episodes(out / "train.mcap")
    assert list(episodes["episode"]) == list(range(6))
    steps = read_steps(out / "train.mcap")
    assert steps["episode"].max() == 5
    assert len(steps) == result.timesteps
    info = read_info(out / "train.mcap")
    run = info.metadata["run"]
    assert run["kind"] == "train" and run["algorithm"] == algo and run["seed"] == "3"
    assert info.config["train"]["algo"] == algo
    # episode seeds: S * 100000 + i
    assert list(episodes["seed"]) == [300_000 + i for i in range(6)]
    # checkpoints every 3 episodes and at the end, each naming its algorithm
    assert (out / "checkpoints" / "episode-00003.zip").is_file()
    ckpt = load_checkpoint(out / "checkpoints" / "final.zip")
    assert ckpt.info.algorithm == algo and ckpt.info.episode == 6
    assert (ckpt.discriminator_state is not None) == ALGORITHMS[algo].gail
    obs = steps.filter(like="observation.").to_numpy(np.float32)[:1]
    # a configuration that stacks observations (obs_history, sac-hil: 2) sees N of them
    obs = np.tile(obs, (1, ckpt.model.observation_space.shape[0] // obs.shape[1]))
    action, _ = ckpt.model.predict(obs, deterministic=True)
    assert action.shape == (1, 2) and np.all(np.abs(action) <= 1)
    log = pd.read_csv(out / "episodes.csv")
    assert len(log) == 6 and {"success", "interventions", "env_return"} <= set(log.columns)
    if ALGORITHMS[algo].eil:
        # no correction before correction_start (2), and the expert did correct after it
        assert log["interventions"][:2].sum() == 0
        assert log["interventions"][2:].sum() > 0
        assert log["interventions"].sum() == steps["is_intervention"].sum()
    elif ALGORITHMS[algo].hil:
        # the selective expert: none before correction_start, then only where a proposal
        # would have taken the wrong way (maybe none in six tiny episodes)
        assert log["interventions"][:2].sum() == 0
        assert log["interventions"].sum() == steps["is_intervention"].sum()
    else:
        assert log["interventions"].sum() == 0
    if ALGORITHMS[algo].gail:
        assert log["disc_accuracy"].between(0, 1).all()


def test_the_same_seed_gives_the_same_run(tmp_path, expert):
    a = train(tiny_config(tmp_path / "a", "sac-eil-gail"), expert=expert)
    b = train(tiny_config(tmp_path / "b", "sac-eil-gail"), expert=expert)
    sa, sb = read_steps(a.recording), read_steps(b.recording)
    cols = [c for c in sa.columns if c not in ("file",)]
    pd.testing.assert_frame_equal(sa[cols], sb[cols])
    pa = load_checkpoint(a.checkpoint).model.policy.state_dict()
    pb = load_checkpoint(b.checkpoint).model.policy.state_dict()
    assert all(np.array_equal(pa[k].numpy(), pb[k].numpy()) for k in pa)
    # and another seed is another run
    c = train(tiny_config(tmp_path / "c", "sac-eil-gail", seed=4), expert=expert)
    sc = read_steps(c.recording)
    assert not np.array_equal(
        sa.filter(like="observation.").to_numpy()[:5], sc.filter(like="observation.").to_numpy()[:5]
    )


def test_a_run_folder_is_never_overwritten_silently(tmp_path, expert):
    config = tiny_config(tmp_path, "sac", episodes=2)
    train(config, expert=expert)
    with pytest.raises(ConfigError, match=r"already holds a finished run.*--overwrite"):
        train(config, expert=expert)
    (tmp_path / "sac" / "summary.json").unlink()
    with pytest.raises(ConfigError, match="already holds an unfinished run"):
        train(config, expert=expert)
    import dataclasses

    again = train(dataclasses.replace(config, overwrite=True), expert=expert)
    assert json.loads((again.out / "summary.json").read_text())["complete"]
    assert len(read_episodes(again.recording)) == 2


def test_with_the_expert_the_buffer_holds_the_executed_correction(tmp_path):
    """The replay buffer's actions are the recording's executed actions, step for step; at
    the corrections they differ from what the policy proposed."""
    from stable_baselines3.common.callbacks import CallbackList, StopTrainingOnMaxEpisodes

    from cathlog.record.writer import Recorder
    from cathlog.train.callbacks import EpisodeLog
    from cathlog.train.envs import make_train_env
    from cathlog.train.run import build_model
    from cathlog.train.schedule import TrainClock

    config = tiny_config(tmp_path, "sac-eil")
    clock = TrainClock()
    with Recorder(tmp_path / "run.mcap", background=False) as recorder:
        env = make_train_env(config, clock=clock, recorder=recorder)
        model = build_model(config, env, None, clock)
        stop = StopTrainingOnMaxEpisodes(config.episodes)
        model.learn(200, callback=CallbackList([EpisodeLog(clock), stop]))
    steps = read_steps(tmp_path / "run.mcap")
    buf = model.replay_buffer
    n = buf.pos  # SB3 stops before storing the very last transition
    assert n == len(steps) - 1
    recorded = steps[["action.translation", "action.rotation"]].to_numpy(np.float32)[:n]
    assert np.allclose(buf.actions[:n, 0], recorded, atol=1e-6)
    corrected = steps["is_intervention"].to_numpy()[:n]
    assert corrected.any() and np.array_equal(buf.interventions[:n, 0], corrected)
    proposed = steps[["policy_action.translation", "policy_action.rotation"]].to_numpy()[:n]
    assert not np.allclose(buf.actions[:n, 0][corrected], proposed[corrected], atol=1e-3)


def test_a_training_recording_has_frames_crossings_and_replays_identically(tmp_path, expert):
    """Training records JPEG frames (FrameConfig.TRAINING), the deviation from the expert
    pose at each crossing for every algorithm, and what `cathlog replay` needs to re-run it."""
    from cathlog.record.reader import read_frame
    from cathlog.replay.flow import ReplayConfig
    from cathlog.replay.flow import run as replay

    config = tiny_config(tmp_path, "sac-eil", env=dataclasses.replace(TINY_ENV, obs_mode="image"))
    result = train(config, expert=expert)
    path = result.out / "train.mcap"
    info = read_info(path)
    assert info.metadata["frames"]["format"] == "jpeg"
    assert info.metadata["frames"]["quality"] == "40"
    assert {"env", "eil", "correction", "fuzzy"} <= set(info.config)
    assert read_frame(path, 0, 0).shape == (144, 192)
    episodes = read_episodes(path)
    assert sum(len(e) for e in episodes["bifurcation_errors"]) > 0
    status, summary = replay(
        ReplayConfig(recording=str(path), mode="actions", out=str(tmp_path / "replay")),
        show_progress=False,
        echo=False,
    )
    assert status == 0, summary


def test_frames_none_records_no_frames_and_a_bad_choice_names_the_flag(tmp_path):
    config = tiny_config(tmp_path, "sac", frames="none", bifurcation_error="off")
    assert config.frames == "none"
    with pytest.raises(ConfigError, match="--frames"):
        tiny_config(tmp_path, "sac", frames="gif")
    with pytest.raises(ConfigError, match="--bifurcation-error"):
        tiny_config(tmp_path, "sac", bifurcation_error="sometimes")


@pytest.mark.parametrize("algo", ["sac", "td3", "sac-hil"])
def test_critic_layer_norm_normalises_the_critics_and_the_checkpoint_keeps_it(
    tmp_path, expert, algo
):
    import torch
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    config = tiny_config(tmp_path, algo, episodes=3, critic_layer_norm=True, gradient_steps=2)
    result = train(config, expert=expert)
    ckpt = load_checkpoint(result.out / "checkpoints" / "final.zip")
    model = ckpt.model
    for critic in (model.critic, model.critic_target):
        norms = [m for q in critic.q_networks for m in q if isinstance(m, torch.nn.LayerNorm)]
        assert len(norms) == critic.n_critics * len(config.net_arch)  # one per hidden layer
    # trained, not left at LayerNorm's initial weight of ones
    trained = [m.weight for m in model.critic.q_networks[0] if isinstance(m, torch.nn.LayerNorm)]
    assert any(not torch.equal(w, torch.ones_like(w)) for w in trained)
    # without it a run builds SB3's own critic
    plain_config = tiny_config(tmp_path / "plain", algo, episodes=1, critic_layer_norm=False)
    plain_run = train(plain_config, expert=expert)
    plain = load_checkpoint(plain_run.out / "checkpoints" / "final.zip")
    sb3 = SACPolicy if ckpt.info.learner == "sac" else TD3Policy
    assert isinstance(model.policy, sb3) and isinstance(plain.model.policy, sb3)
    assert not any(
        isinstance(m, torch.nn.LayerNorm) for q in plain.model.critic.q_networks for m in q
    )
    assert read_info(result.out / "train.mcap").config["train"]["critic_layer_norm"] is True


def test_a_config_saved_before_critic_layer_norm_keeps_the_plain_critics(tmp_path):
    from cathlog.train.config import load_train_config

    config = tiny_config(tmp_path)
    # today's shared learner
    assert config.critic_layer_norm and config.gradient_steps == 4
    assert config.time_limit_bootstrap is False
    old = config.to_dict()
    # as train-config.json was written before the fields
    del old["critic_layer_norm"], old["time_limit_bootstrap"]
    (tmp_path / "old.json").write_text(json.dumps(old))
    loaded = load_train_config(tmp_path / "old.json")
    assert loaded.critic_layer_norm is False and loaded.time_limit_bootstrap is True
    (tmp_path / "new.json").write_text(json.dumps(config.to_dict()))
    loaded = load_train_config(tmp_path / "new.json")
    assert loaded.critic_layer_norm is True and loaded.time_limit_bootstrap is False
    # a value that is not a boolean (--set critic_layer_norm=yes) names the setting
    with pytest.raises(
        ConfigError, match=r"critic_layer_norm=\.\.\. must be true or false, got 'yes'"
    ):
        tiny_config(tmp_path, critic_layer_norm="yes")
