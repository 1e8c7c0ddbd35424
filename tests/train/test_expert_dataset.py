"""The trainer reads its expert data from a real LeRobot dataset: recorded, converted, loaded."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cathlog.errors import ExpertDataError
from cathlog.record.session import RecordConfig
from cathlog.record.session import run as record
from cathlog.train import train
from cathlog.train.expert_data import load_expert_data
from tests.train.conftest import tiny_config


def _dataset(tmp_path, policy: str, episodes: int):
    from cathlog.datasets import ConvertConfig, convert

    rec = tmp_path / f"rec-{policy}"
    config = RecordConfig(policy=policy, episodes=episodes, out=str(rec), frame_every=0, seed=7)
    record(config, progress=False)
    out = tmp_path / f"ds-{policy}"
    convert(ConvertConfig(sources=(str(rec),), out=str(out), images="none", progress=False))
    return out


@pytest.fixture(scope="module")
def expert_dataset(tmp_path_factory):
    return _dataset(tmp_path_factory.mktemp("expert"), "expert", 2)


def test_gail_trains_from_a_converted_expert_recording(expert_dataset, tmp_path):
    data = load_expert_data(expert_dataset)
    assert data.episodes == 2 and data.size >= 6
    assert data.is_intervention.any() and not data.is_intervention.all()  # pushes + corrections
    assert np.all(np.abs(data.actions) <= 1.0)
    config = tiny_config(tmp_path, "sac-gail", episodes=3, expert_data=str(expert_dataset))
    result = train(config)
    assert result.episodes == 3


def test_a_dataset_without_expert_data_is_refused(tmp_path):
    ds = _dataset(tmp_path, "heuristic", 1)
    with pytest.raises(ExpertDataError, match=r"--expert-data .*holds no expert data"):
        load_expert_data(ds)


def test_a_folder_that_is_no_dataset_or_another_env_is_refused(expert_dataset, tmp_path):
    with pytest.raises(ExpertDataError, match="is not a LeRobot dataset"):
        load_expert_data(tmp_path)
    with pytest.raises(ExpertDataError, match="observation names"):
        load_expert_data(expert_dataset, obs_names=("tip_x", "tip_y"))
    config = tiny_config(tmp_path, "sac-gail", expert_data=str(tmp_path / "nothing"))
    with pytest.raises(ExpertDataError, match="no such dataset folder"):
        train(dataclasses.replace(config))
