"""record -> convert -> load: what the dataset holds equals what the MCAP holds."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from cathlog import constants as K
from cathlog.datasets import ConvertConfig, convert, dataset_info, load_transitions
from cathlog.datasets.convert import CATHLOG_META
from cathlog.errors import DatasetError
from cathlog.record import reader
from tests.datasets.conftest import FRAME_SHAPE, Ep, frame, make_recording

torch.set_num_threads(1)
REPO = "local/test"


def _lerobot(root, **kwargs):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(REPO, root=root, video_backend="pyav", **kwargs)


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    """A 3-episode recording converted with lossless images (shared by the tests below)."""
    tmp = tmp_path_factory.mktemp("roundtrip")
    rec = make_recording(tmp / "rec" / "run.mcap")
    out = tmp / "ds"
    result = convert(
        ConvertConfig(
            sources=(str(rec),), out=str(out), repo_id=REPO, images="image", progress=False
        )
    )
    return rec, out, result


def test_states_actions_rewards_and_flags_equal_the_recording_float32_exactly(converted):
    rec, out, result = converted
    steps = reader.read_steps(rec)
    t = load_transitions(out)
    assert (result.episodes, result.frames) == (3, len(steps)) == (3, len(t.rewards))
    obs_cols = [f"observation.{n}" for n in K.OBS_NAMES]
    np.testing.assert_array_equal(t.observations, steps[obs_cols].to_numpy(np.float32))
    assert t.observations.dtype == np.float32 and t.actions.dtype == np.float32
    np.testing.assert_array_equal(
        t.actions, steps[["action.translation", "action.rotation"]].to_numpy(np.float32)
    )
    np.testing.assert_array_equal(
        t.policy_actions,
        steps[["policy_action.translation", "policy_action.rotation"]].to_numpy(np.float32),
    )
    np.testing.assert_array_equal(t.rewards, steps.reward.to_numpy(np.float32))
    np.testing.assert_array_equal(t.terminated, steps.terminated.to_numpy(bool))
    np.testing.assert_array_equal(t.truncated, steps.truncated.to_numpy(bool))
    np.testing.assert_array_equal(t.is_intervention, steps.is_intervention.to_numpy(bool))
    assert t.is_intervention.sum() == 2  # episodes 0 and 2 have one correction each
    # policy action differs from the executed one exactly on the corrections
    differs = (t.policy_actions != t.actions).any(axis=1)
    np.testing.assert_array_equal(differs, t.is_intervention)


def test_episode_boundaries_lengths_and_next_observations(converted):
    rec, out, _ = converted
    episodes = reader.read_episodes(rec)
    steps = reader.read_steps(rec)
    t = load_transitions(out)
    lengths = np.bincount(t.episode_index)
    assert lengths.tolist() == episodes.length.tolist() == [5, 5, 4]
    assert t.dones.sum() == 3 and np.flatnonzero(t.dones).tolist() == [4, 9, 13]
    obs_cols = [f"observation.{n}" for n in K.OBS_NAMES]
    final_cols = [f"final_observation.{n}" for n in K.OBS_NAMES]
    for e, row in episodes.iterrows():
        mine = t.episode_index == e
        recorded = steps[steps.episode == e][obs_cols].to_numpy(np.float32)
        expected_next = np.vstack([recorded[1:], row[final_cols].to_numpy(np.float32)])
        np.testing.assert_array_equal(t.next_observations[mine], expected_next)


def test_images_equal_the_recorded_frames_exactly(converted):
    rec, out, _ = converted
    ds = _lerobot(out)
    recorded = {(f.episode, f.step): f.image for f in reader.iter_frames(rec)}
    for i in range(len(ds)):
        item = ds[i]
        e, k = int(item["episode_index"]), int(item["frame_index"])
        image = item[K.LR_OBS_IMAGE]  # float32 (3, H, W) in [0, 1]
        assert image.shape == (3, *FRAME_SHAPE)
        pixels = (image * 255).round().to(torch.uint8).numpy()
        for channel in pixels:  # gray stored as R = G = B
            np.testing.assert_array_equal(channel, recorded[(e, k)])
        np.testing.assert_array_equal(channel, frame(e, k))
        assert int(item[K.LR_FRAME_AGE]) == 0


def test_corrections_task_and_provenance(converted):
    rec, out, _ = converted
    ds = _lerobot(out)
    item = ds[2]  # episode 0, step 2: corrected
    assert bool(item[K.LR_IS_INTERVENTION])
    assert int(item[K.LR_FUZZY_ITERATIONS]) == 3 and bool(item[K.LR_FUZZY_CONVERGED])
    np.testing.assert_allclose(item[K.LR_FUZZY_FINAL_ERROR].numpy(), [2.5, -2.5])
    np.testing.assert_allclose(item[K.LR_FUZZY_NET_MOTION].numpy(), [1.5 + 2.5 + 3.5, -30.0])
    np.testing.assert_allclose(float(item[K.LR_SIM_TIME]), 1.4, rtol=1e-6)
    plain = ds[1]
    assert int(plain[K.LR_FUZZY_ITERATIONS]) == 0
    assert plain[K.LR_FUZZY_NET_MOTION].abs().sum() == 0
    assert item["task"] == "steer the catheter to left in the example-y phantom"
    features = ds.meta.features
    assert features[K.LR_OBS_STATE]["names"] == list(K.OBS_NAMES)
    assert features[K.LR_ACTION]["names"] == list(K.ACTION_NAMES)
    lerobots = {"timestamp", "frame_index", "episode_index", "index", "task_index"}
    assert set(features) - lerobots >= set(_OURS)
    assert all(ft.get("names") for key, ft in features.items() if key not in lerobots)

    info = dataset_info(out)
    assert (info["episodes"], info["frames"], info["fps"]) == (3, 14, 1)
    [src] = info["sources"]
    assert src["file"] == "run.mcap" and len(src["sha256"]) == 64
    import hashlib

    assert src["sha256"] == hashlib.sha256(rec.read_bytes()).hexdigest()
    assert src["run"]["policy"] == "expert" and src["cathlog_version"] == "0.1.0"
    assert "git_commit" in src and src["seed"] == "40"
    assert info["expert"] == {
        "demonstration": True,
        "policies": ["expert"],
        "intervention_frames": 2,
        "has_expert_data": True,
    }
    assert [e["seed"] for e in info["episode_sources"]] == [40, 41, 42]
    assert json.loads((out / CATHLOG_META).read_text())["config"]["images"] == "image"


_OURS = (
    K.LR_OBS_STATE,
    K.LR_ACTION,
    K.LR_REWARD,
    K.LR_NEXT_OBS_STATE,
    K.LR_POLICY_ACTION,
    K.LR_REWARD_TERMS,
    K.LR_FUZZY_FINAL_ERROR,
    K.LR_FUZZY_NET_MOTION,
    K.LR_OBS_IMAGE,
)


def test_delta_timestamps_windows(converted):
    _, out, _ = converted
    # fps = 1: the dataset clock counts decisions, so -1 s is the previous step
    ds = _lerobot(out, delta_timestamps={K.LR_OBS_STATE: [-1.0, 0.0], K.LR_ACTION: [0.0, 1.0]})
    t = load_transitions(out)
    item = ds[1]
    np.testing.assert_array_equal(item[K.LR_OBS_STATE].numpy(), t.observations[0:2])
    np.testing.assert_array_equal(item[K.LR_ACTION].numpy(), t.actions[1:3])
    first = ds[5]  # episode 1's first step: its past is padding, not episode 0
    assert first[f"{K.LR_OBS_STATE}_is_pad"].tolist() == [True, False]
    last = ds[4]  # episode 0's last step: its future is padding
    assert last[f"{K.LR_ACTION}_is_pad"].tolist() == [False, True]


def test_plain_lerobot_dataset_iterates_in_a_torch_dataloader(converted):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    _, out, result = converted
    ds = LeRobotDataset(REPO, root=out)
    loader = torch.utils.data.DataLoader(ds, batch_size=4, shuffle=False)
    seen = 0
    for batch in loader:
        assert batch[K.LR_OBS_STATE].shape[1:] == (12,)
        assert batch[K.LR_OBS_IMAGE].shape[1:] == (3, *FRAME_SHAPE)
        seen += len(batch[K.LR_REWARD])
    assert seen == result.frames


def test_load_as_torch_expert_selection_and_obs_names(converted):
    _, out, _ = converted
    t = load_transitions(out, as_torch=True)
    assert isinstance(t.observations, torch.Tensor) and t.observations.dtype == torch.float32
    assert t.terminated.dtype == torch.bool and t.episode_index.dtype == torch.int64
    batch = load_transitions(out).to_torch()
    assert set(batch) >= {"observations", "actions", "rewards", "next_observations"}
    expert = load_transitions(out, select="expert")
    assert len(expert.rewards) == 2 and expert.is_intervention.all()
    np.testing.assert_array_equal(expert.episode_index, [0, 2])

    wrong = (*K.OBS_NAMES[:-1], "something_else")
    with pytest.raises(DatasetError, match=r"12 observation fields.*something_else"):
        load_transitions(out, obs_names=wrong)
    with pytest.raises(DatasetError, match="11 fields"):
        load_transitions(out, obs_names=K.OBS_NAMES[:-1])
    assert load_transitions(out, obs_names=None).observations.shape == (14, 12)


def test_frame_every_holds_the_latest_frame_and_says_how_old(tmp_path):
    rec = make_recording(tmp_path / "rec.mcap", (Ep(length=5),), frame_every=2)
    out = tmp_path / "ds"
    convert(
        ConvertConfig(
            sources=(str(rec),), out=str(out), repo_id=REPO, images="image", progress=False
        )
    )
    ds = _lerobot(out)
    ages = [int(ds[i][K.LR_FRAME_AGE]) for i in range(len(ds))]
    assert ages == [0, 1, 0, 1, 0]
    pixels = (ds[3][K.LR_OBS_IMAGE][0] * 255).round().to(torch.uint8).numpy()
    np.testing.assert_array_equal(pixels, frame(0, 2))  # step 3 shows the state of step 2


@pytest.mark.slow
def test_real_expert_recording_to_video_dataset(tmp_path):
    """`cathlog record --policy expert` -> `--images video`: the study's expert dataset."""
    from cathlog.record.session import RecordConfig, run

    rec = run(
        RecordConfig(policy="expert", episodes=2, out=str(tmp_path / "rec"), frames="raw"),
        progress=False,
    )
    out = tmp_path / "ds"
    convert(ConvertConfig(sources=(str(tmp_path / "rec"),), out=str(out), progress=False))
    steps = reader.read_steps(rec["path"])
    t = load_transitions(out)
    assert len(t.rewards) == len(steps) and t.is_intervention.sum() == steps.is_intervention.sum()
    assert t.is_intervention.any() and t.terminated[-1]
    ds = _lerobot(out)
    image = ds[2][K.LR_OBS_IMAGE]
    assert image.shape == (3, 720, 960)
    gray = (image.mean(0) * 255).numpy()
    frames = [f.image for f in reader.iter_frames(rec["path"], episode=0)]
    errors = [np.abs(gray - f).mean() for f in frames]
    # AV1 is lossy (~2.6 gray levels off here); the neighbouring states' frames are ~6 off
    assert int(np.argmin(errors)) == 2 and errors[2] < 4.0
    info = dataset_info(out)
    assert info["expert"]["demonstration"] and info["images"] == "video"
    assert info["task"] == "steer the catheter to renal_l in the renal phantom"
