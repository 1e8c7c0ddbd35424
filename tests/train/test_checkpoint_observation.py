"""A checkpoint says which observation its policy reads; one trained on other fields is refused
before it acts."""

from __future__ import annotations

import dataclasses
import json
import zipfile

import pytest

from cathlog import constants as K
from cathlog.errors import CathlogError, CheckpointError
from cathlog.sim.env import BifurcationNavEnv
from cathlog.train.checkpoint import (
    META_MEMBER,
    check_observation,
    read_checkpoint_info,
    save_checkpoint,
)
from cathlog.train.policy import make_policy
from tests.train.conftest import TINY_ENV


def _checkpoint(tmp_path, env_config, name):
    from stable_baselines3 import SAC

    env = BifurcationNavEnv(env_config)
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, learning_starts=8, seed=0)
    model.learn(16)
    config = {"seed": 1, "env": dataclasses.asdict(env_config)}
    return save_checkpoint(
        model, tmp_path / name, algorithm="sac", learner="sac", episode=1, config=config
    )


@pytest.fixture(scope="module")
def paper12_checkpoint(tmp_path_factory):
    return _checkpoint(tmp_path_factory.mktemp("ckpt"), TINY_ENV, "paper12.zip")


def test_a_checkpoint_records_its_observation_version(paper12_checkpoint, tmp_path):
    assert read_checkpoint_info(paper12_checkpoint).observation == K.OBS_PAPER12
    route_env = dataclasses.replace(TINY_ENV, observation=K.OBS_ROUTE)
    route = _checkpoint(tmp_path, route_env, "route.zip")
    info = read_checkpoint_info(route)
    assert info.observation == K.OBS_ROUTE
    policy = make_policy(str(route), BifurcationNavEnv(route_env))  # the same fields: acts
    obs, _ = BifurcationNavEnv(route_env).reset(seed=0)
    assert policy.act(obs).shape == (2,)


def test_a_checkpoint_trained_on_other_fields_is_refused_with_the_fix(paper12_checkpoint):
    env = BifurcationNavEnv(dataclasses.replace(TINY_ENV, observation=K.OBS_ROUTE))
    with pytest.raises(CheckpointError) as caught:
        make_policy(str(paper12_checkpoint), env)
    message = str(caught.value)
    assert isinstance(caught.value, CathlogError)
    assert str(paper12_checkpoint) in message  # names the checkpoint
    assert "'paper12' (12 fields)" in message and "'route' (22 fields)" in message
    assert "--observation paper12" in message  # and the fix
    check_observation(read_checkpoint_info(paper12_checkpoint), K.OBS_PAPER12)  # accepted


def test_a_checkpoint_saved_before_versions_reads_as_paper12(paper12_checkpoint, tmp_path):
    # the same file without the "observation" key, as checkpoints were written before it
    old = tmp_path / "old.zip"
    with zipfile.ZipFile(paper12_checkpoint) as src, zipfile.ZipFile(old, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == META_MEMBER:
                meta = json.loads(data)
                del meta["observation"]
                data = json.dumps(meta).encode()
            dst.writestr(item, data)
    info = read_checkpoint_info(old)
    assert info.observation == K.OBS_PAPER12
    with pytest.raises(CheckpointError, match="trained on observation 'paper12'"):
        check_observation(info, K.OBS_ROUTE)


def test_each_configuration_observes_its_own_fields_unless_told_otherwise():
    from cathlog.train.config import TrainConfig, train_config_from_dict

    assert TrainConfig(algo="sac").env.observation == K.OBS_PAPER12  # the paper's 12
    hil = TrainConfig(algo="sac-hil")
    assert hil.observation == hil.env.observation == K.OBS_ROUTE  # ours sees the route
    mine = TrainConfig(algo="sac-hil", observation=K.OBS_PAPER12)
    assert mine.env.observation == K.OBS_PAPER12
    route_env = dataclasses.replace(TINY_ENV, observation=K.OBS_ROUTE)
    assert TrainConfig(algo="sac", env=route_env).observation == K.OBS_ROUTE  # the env's kept
    # a config saved before the field: the env's observation is what it ran with
    old = TrainConfig(algo="sac-hil", observation=K.OBS_PAPER12).to_dict()
    del old["observation"]
    assert train_config_from_dict(old).env.observation == K.OBS_PAPER12
    with pytest.raises(CathlogError, match="--observation"):
        TrainConfig(algo="sac", observation="paper13")
