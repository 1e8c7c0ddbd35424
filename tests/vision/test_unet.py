"""The U-Net: a tiny one trained in the test beats an empty mask; checkpoints are checked."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cathlog.errors import CheckpointError, ConfigError
from cathlog.vision import estimate_pose, mask_iou
from cathlog.vision.synthetic import draw_catheter_frame
from cathlog.vision.unet import (
    CHECKPOINT_FORMAT,
    TrainConfig,
    UNet,
    UNetConfig,
    UNetSegmenter,
    load_unet,
    predict_proba,
    save_checkpoint,
    train_unet,
)

TINY = UNetConfig(base_channels=4, depth=2)


def _tiny_data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """n 64x64 frames with a 5 px catheter entering from the bottom, and their masks."""
    rng = np.random.default_rng(seed)
    frames, masks = [], []
    for i in range(n):
        s = draw_catheter_frame(
            (64, 64),
            entry_px=(rng.uniform(10, 54), 63.0),
            shaft_angle_deg=rng.uniform(60, 120),
            shaft_len_px=20.0,
            bend_len_px=25.0,
            bend_deg=rng.uniform(-35, 35),
            width_px=5,
            vessel_width_px=None,
            seed=seed * 100 + i,
        )
        frames.append(s.frame)
        masks.append(s.mask)
    return np.stack(frames), np.stack(masks)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    frames, masks = _tiny_data(8)
    path = tmp_path_factory.mktemp("unet") / "tiny.pt"
    result = train_unet(
        frames,
        masks,
        config=TINY,
        train=TrainConfig(steps=40, batch_size=4, crop_px=None, lr=1e-2),
        checkpoint_path=path,
    )
    return result


def test_tiny_unet_beats_an_all_background_mask(trained):
    frames, masks = _tiny_data(3, seed=1)
    ious = [
        mask_iou(predict_proba(trained.model, f) > 0.5, m)
        for f, m in zip(frames, masks, strict=True)
    ]
    background = [mask_iou(np.zeros_like(m), m) for m in masks]  # 0: no overlap at all
    assert np.mean(ious) > 0.3 > np.mean(background)
    assert trained.losses[-1] < trained.losses[0]


def test_training_leaves_torch_threads_as_they_were(trained):
    threads = torch.get_num_threads()
    frames, masks = _tiny_data(2)
    train_unet(frames, masks, config=TINY, train=TrainConfig(steps=1, batch_size=2, crop_px=32))
    assert torch.get_num_threads() == threads


def test_checkpoint_round_trip_and_segmenter_by_path(trained):
    frames, _ = _tiny_data(1, seed=2)
    model = load_unet(trained.checkpoint_path, expected=TINY)
    assert model.config == TINY
    assert np.allclose(predict_proba(model, frames[0]), predict_proba(trained.model, frames[0]))
    payload = torch.load(trained.checkpoint_path, weights_only=True)
    assert payload["format"] == CHECKPOINT_FORMAT and payload["config"]["base_channels"] == 4
    seg = UNetSegmenter(trained.checkpoint_path, keep_largest=False)
    mask = seg(frames[0])
    assert mask.shape == frames[0].shape and mask.dtype == bool


def test_unet_segmenter_fits_estimate_pose(trained):
    s = draw_catheter_frame(bend_deg=20.0)
    est = estimate_pose(s.frame, segmenter=UNetSegmenter(trained.model), entry_px=(900, 650))
    assert isinstance(est.ok, bool)  # same call signature; quality is not this model's job


def test_checkpoint_with_another_config_names_file_and_field(trained):
    with pytest.raises(CheckpointError) as info:
        load_unet(trained.checkpoint_path, expected=UNetConfig(base_channels=16, depth=2))
    msg = str(info.value)
    assert str(trained.checkpoint_path) in msg and "base_channels=4" in msg and "16" in msg


def test_weights_that_do_not_fit_the_config_are_named(trained, tmp_path):
    payload = torch.load(trained.checkpoint_path, weights_only=True)
    payload["config"]["base_channels"] = 8  # config says 8, tensors are for 4
    path = tmp_path / "lying.pt"
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r"lying\.pt.*shape mismatches"):
        load_unet(path)


@pytest.mark.parametrize("case", ["missing", "not-torch", "other-format", "old-config"])
def test_bad_checkpoint_files_are_checkpoint_errors(tmp_path, case):
    path = tmp_path / f"{case}.pt"
    if case == "not-torch":
        path.write_text("hello")
    elif case == "other-format":
        torch.save({"format": "someone.else/2", "state_dict": {}}, path)
    elif case == "old-config":
        save_checkpoint(path, UNet(TINY))
        payload = torch.load(path, weights_only=True)
        payload["config"]["width"] = 3
        torch.save(payload, path)
    with pytest.raises(CheckpointError, match=case):
        load_unet(path)


def test_training_arrays_are_checked():
    frames, masks = _tiny_data(1)
    with pytest.raises(ConfigError, match="masks"):
        train_unet(frames, masks[:, :32], config=TINY, train=TrainConfig(steps=1))
    with pytest.raises(ConfigError, match="crop_px"):
        train_unet(frames, masks, config=TINY, train=TrainConfig(steps=1, crop_px=30))
