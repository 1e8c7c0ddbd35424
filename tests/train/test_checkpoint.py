"""Checkpoints load without unpickling anything from the file; tampered or corrupt ones are
refused with one clear error."""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile

import numpy as np
import pytest

from cathlog.errors import CheckpointError
from cathlog.train.checkpoint import (
    META_MEMBER,
    load_checkpoint,
    read_checkpoint_info,
    save_checkpoint,
)
from tests.train.conftest import TINY_ENV


class _Canary:
    """Unpickling this writes a file: proof that code from the checkpoint ran."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    from stable_baselines3 import SAC

    from cathlog.sim.env import BifurcationNavEnv

    env = BifurcationNavEnv(TINY_ENV)
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, learning_starts=8, seed=0)
    model.learn(16)
    path = tmp_path_factory.mktemp("ckpt") / "final.zip"
    save_checkpoint(model, path, algorithm="sac", learner="sac", episode=1, config={"seed": 5})
    return path


def _rewrite(src, dst, edit):
    """Copy a checkpoint, passing its ``data`` JSON through ``edit``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            blob = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(blob)
                edit(data)
                blob = json.dumps(data).encode()
            zout.writestr(item, blob)
    return dst


def _payload(canary_path) -> dict:
    return {
        ":type:": "<class 'x'>",
        ":serialized:": base64.b64encode(pickle.dumps(_Canary(canary_path))).decode(),
    }


def test_a_checkpoint_loads_and_acts_and_says_what_it_is(checkpoint):
    ckpt = load_checkpoint(checkpoint)
    assert ckpt.info.algorithm == "sac" and ckpt.info.learner == "sac"
    assert ckpt.info.episode == 1 and ckpt.info.seed == 5
    assert read_checkpoint_info(checkpoint).algorithm == "sac"
    action, _ = ckpt.model.predict(np.zeros(12, np.float32), deterministic=True)
    assert action.shape == (2,)
    # a plain SB3 load reads the same file
    from stable_baselines3 import SAC

    plain = SAC.load(checkpoint, device="cpu")
    obs = np.linspace(-1, 1, 12, dtype=np.float32)
    assert np.allclose(
        plain.predict(obs, deterministic=True)[0], ckpt.model.predict(obs, deterministic=True)[0]
    )


def test_a_pickled_entry_cathlog_cannot_replace_is_refused_not_run(checkpoint, tmp_path):
    canary = tmp_path / "canary"
    bad = _rewrite(checkpoint, tmp_path / "bad.zip", lambda d: d.update(evil=_payload(canary)))
    with pytest.raises(
        CheckpointError, match=r"keys a SAC or TD3 checkpoint does not have .*evil.*refused"
    ):
        load_checkpoint(bad)
    assert not canary.exists()


def test_a_known_pickled_entry_is_replaced_never_unpickled(checkpoint, tmp_path):
    canary = tmp_path / "canary"

    def edit(data):
        for key in ("lr_schedule", "policy_class", "_last_obs", "ep_info_buffer"):
            data[key] = {**data[key], ":serialized:": _payload(canary)[":serialized:"]}

    swapped = _rewrite(checkpoint, tmp_path / "swapped.zip", edit)
    ckpt = load_checkpoint(swapped)
    assert not canary.exists()
    assert ckpt.model.predict(np.zeros(12, np.float32), deterministic=True)[0].shape == (2,)


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda raw: raw[: len(raw) // 2], "truncated"),
        (lambda raw: raw[:-200], "truncated"),
        (lambda raw: b"garbage" * 10, "not a zip archive"),
    ],
)
def test_a_corrupt_checkpoint_is_one_clear_error(checkpoint, tmp_path, damage, message):
    bad = tmp_path / "bad.zip"
    bad.write_bytes(damage(checkpoint.read_bytes()))
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(bad)


def test_corrupt_members_and_wrong_shapes_are_clear(checkpoint, tmp_path):
    def no_data(src, dst):
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
            for item in zin.infolist():
                if item.filename != "data":
                    zout.writestr(item, zin.read(item.filename))
        return dst

    with pytest.raises(CheckpointError, match=r"no 'data' entry.*or truncated"):
        load_checkpoint(no_data(checkpoint, tmp_path / "nodata.zip"))

    def shape(d):
        d["observation_space"]["_shape"] = [13]

    with pytest.raises(CheckpointError, match="observation_space has no readable shape"):
        load_checkpoint(_rewrite(checkpoint, tmp_path / "shape.zip", shape))

    with zipfile.ZipFile(checkpoint) as zin, zipfile.ZipFile(tmp_path / "meta.zip", "w") as z:
        for item in zin.infolist():
            blob = b"{not json" if item.filename == META_MEMBER else zin.read(item.filename)
            z.writestr(item, blob)
    with pytest.raises(CheckpointError, match=r"cathlog-checkpoint.json.*not valid JSON"):
        read_checkpoint_info(tmp_path / "meta.zip")
    with pytest.raises(CheckpointError, match="no such file"):
        load_checkpoint(tmp_path / "missing.zip")
    with pytest.raises(CheckpointError, match=r"folder without checkpoints/final.zip"):
        load_checkpoint(tmp_path)


def test_a_td3_checkpoint_with_action_noise_loads_safely(tmp_path):
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    from cathlog.sim.env import BifurcationNavEnv

    env = BifurcationNavEnv(TINY_ENV)
    noise = NormalActionNoise(np.zeros(2), np.full(2, 0.1))
    kwargs = {"policy_kwargs": {"net_arch": [8]}, "learning_starts": 8, "seed": 0}
    model = TD3("MlpPolicy", env, action_noise=noise, **kwargs)
    model.learn(16)
    buf = io.BytesIO()
    model.save(buf)
    (tmp_path / "td3.zip").write_bytes(buf.getvalue())
    ckpt = load_checkpoint(tmp_path / "td3.zip")
    assert ckpt.info.learner == "td3" and ckpt.info.algorithm == "td3"
    assert ckpt.model.action_noise is None


@pytest.mark.parametrize(
    "key, value, expected",
    [
        ("critic_layer_norm", "yes", "expected bool"),
        ("use_sde", 1, "expected bool"),
        ("n_critics", True, "expected int"),
        ("net_arch", [64, "64"], "expected a list of positive layer widths"),
        ("net_arch", {"pi": [8], "qf": [-1]}, "expected a list of positive layer widths"),
    ],
)
def test_policy_kwargs_of_the_wrong_type_are_refused(checkpoint, tmp_path, key, value, expected):
    # a string where a flag belongs would be taken as true and build another network
    bad = _rewrite(
        checkpoint, tmp_path / "kwargs.zip", lambda d: d["policy_kwargs"].update({key: value})
    )
    with pytest.raises(CheckpointError, match=rf"policy_kwargs\.{key} is .*{expected}.*altered"):
        load_checkpoint(bad)
