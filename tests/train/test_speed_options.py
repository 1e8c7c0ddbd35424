"""The learner's device and the discriminator's cadence (issue 21): defaults unchanged."""

from __future__ import annotations

import pytest

from cathlog.errors import ConfigError
from cathlog.train.config import TrainConfig
from tests.train.conftest import TINY_ENV, tiny_config


def test_the_device_is_the_cpu_by_default_and_the_learner_uses_it(tmp_path, expert):
    import torch

    from cathlog.train.envs import make_train_env
    from cathlog.train.run import build_model
    from cathlog.train.schedule import TrainClock

    config = tiny_config(tmp_path, "sac-gail")
    assert TrainConfig().device == "cpu" and config.device == "cpu"
    clock = TrainClock()
    model = build_model(config, make_train_env(config, clock=clock), expert, clock)
    assert model.device == torch.device("cpu")
    disc = model.cathlog_parts.gail.discriminator
    assert {p.device for p in disc.parameters()} == {torch.device("cpu")}


def test_cuda_is_refused_with_a_clear_error_where_torch_sees_no_gpu(monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ConfigError, match=r"--device 'cuda'.*no CUDA GPU.*--device cpu"):
        TrainConfig(device="cuda", env=TINY_ENV)
    with pytest.raises(ConfigError, match=r"--device must be cpu, cuda or cuda:N, got 'gpu'"):
        TrainConfig(device="gpu", env=TINY_ENV)


def test_the_train_command_takes_a_device_flag():
    import argparse

    from cathlog.commands.train import add_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert config_from_args(parser.parse_args([])).device == "cpu"
    assert config_from_args(parser.parse_args(["--device", "cpu"])).device == "cpu"


def test_disc_every_updates_the_discriminator_at_one_step_in_n(tmp_path, expert):
    from cathlog.train.run import train

    with pytest.raises(ConfigError, match=r"disc_every=\.\.\. must be > 0, got 0"):
        tiny_config(tmp_path, "sac-gail", disc_every=0)
    import stable_baselines3 as sb3

    import cathlog.train.gail as gail

    counts = {}
    for every in (1, 3):
        config = tiny_config(tmp_path / str(every), "sac-gail", disc_every=every)
        seen = {"d": 0, "learner": 0}
        d_update, learner_train = gail.GailTrainer.update, sb3.SAC.train

        def d_counting(self, buffer, _seen=seen, _f=d_update):
            _seen["d"] += 1
            return _f(self, buffer)

        def learner_counting(self, *args, _seen=seen, _f=learner_train, **kwargs):
            _seen["learner"] += 1
            return _f(self, *args, **kwargs)

        gail.GailTrainer.update, sb3.SAC.train = d_counting, learner_counting
        try:
            train(config, expert=expert)
        finally:
            gail.GailTrainer.update, sb3.SAC.train = d_update, learner_train
        counts[every] = seen
    steps = config.gradient_steps  # D steps at a due call: disc_updates (1) x gradient steps
    assert counts[1]["d"] == steps * counts[1]["learner"] > 0  # D at every learner call
    # the first call updates D, then one call in three
    assert counts[3]["d"] == steps * -(-counts[3]["learner"] // 3) > 0
