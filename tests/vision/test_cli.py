import json

import pytest

from cathlog.cli import main
from cathlog.errors import ConfigError
from cathlog.train.segmenter import VisionEvalConfig, VisionTrainConfig, evaluate, train
from cathlog.vision.perception import PerceptionConfig, make_segmenter


def test_train_saves_a_loadable_checkpoint_with_its_config(tmp_path):
    from cathlog.vision.unet import UNetSegmenter, load_unet

    out = tmp_path / "unet.pt"
    config = VisionTrainConfig(str(out), originals=3, steps=3, crop_px=32, base_channels=4, depth=2)
    assert train(config, progress=False) == out
    model = load_unet(out)
    assert model.config.base_channels == 4 and model.config.depth == 2
    record = json.loads((tmp_path / "unet.pt.json").read_text())
    assert record["config"]["steps"] == 3 and len(record["losses"]) == 3
    assert isinstance(make_segmenter(str(out)), UNetSegmenter)
    with pytest.raises(ConfigError, match="exists; pass --overwrite"):
        train(config, progress=False)


def test_eval_reports_accuracy_against_ground_truth():
    m = evaluate(VisionEvalConfig(frames=6, seed=77))
    assert m["failure_rate"] == 0.0
    assert m["tip_median_px"] < 3.0 and m["iou_median"] > 0.8


def test_bad_segmenter_names_are_clear_errors(tmp_path, capsys):
    with pytest.raises(ConfigError, match="threshold' or a U-Net checkpoint"):
        PerceptionConfig(segmenter="yolo")
    with pytest.raises(ConfigError, match="cathlog vision train"):
        make_segmenter(str(tmp_path / "missing.pt"))
    assert main(["vision", "eval", "--segmenter", str(tmp_path / "missing.pt")]) == 2
    assert "does not exist" in capsys.readouterr().err
