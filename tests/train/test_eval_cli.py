"""Autonomous evaluation on a phantom the policy never saw; the train and eval verbs; the
checkpoint's algorithm in recordings made with it; one clear error for each bad input."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from cathlog.cli import main
from cathlog.errors import ConfigError, ExpertDataError
from cathlog.record.reader import read_episodes, read_info, read_steps
from cathlog.train import EvalConfig, TrainConfig, evaluate, train
from cathlog.train.expert_data import check_expert_data
from tests.train.conftest import tiny_config


@pytest.fixture(scope="module")
def trained(tmp_path_factory, expert):
    """A tiny sac-eil run, trained with the expert in the loop."""
    tmp = tmp_path_factory.mktemp("run")
    return train(tiny_config(tmp, "sac-eil", episodes=4), expert=expert)


@pytest.mark.parametrize("phantom", ["tortuous", "example-y"])
def test_eval_runs_the_policy_alone_on_a_phantom_it_never_saw(
    trained, tmp_path, phantom, example_y_path
):
    target = str(example_y_path) if phantom == "example-y" else phantom
    result = evaluate(
        EvalConfig(
            checkpoint=str(trained.out),
            phantom=target,
            episodes=3,
            out=str(tmp_path / "ev"),
            progress=False,
        )
    )
    assert result.episodes == 3 and result.train_phantom == "renal"
    assert f"on {target}" in result.line() and "(trained on renal, seed 3)" in result.line()
    rec = tmp_path / "ev" / "eval.mcap"
    run = read_info(rec).metadata["run"]
    assert run["kind"] == "eval" and run["algorithm"] == "sac-eil"
    assert run["phantom"] == target and run["train_phantom"] == "renal" and run["seed"] == "3"
    episodes = read_episodes(rec)
    assert list(episodes["seed"]) == [result.seed + i for i in range(3)]
    steps = read_steps(rec)
    assert not steps["is_intervention"].any() and set(steps["source"]) == {"policy"}
    # deterministic: the same policy on the same episodes does the same
    again = evaluate(dataclasses.replace(result_config(trained, target), out=str(tmp_path / "b")))
    a = steps.filter(like="action.").to_numpy()
    b = read_steps(again.out / "eval.mcap").filter(like="action.").to_numpy()
    assert np.array_equal(a, b)
    assert json.loads((tmp_path / "ev" / "eval-summary.json").read_text())["complete"]


def result_config(trained, phantom):
    return EvalConfig(checkpoint=str(trained.out), phantom=phantom, episodes=3, progress=False)


def test_train_and_eval_verbs_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "--algo", "sac", "--episodes", "2", "--out", str(out), "--quiet"]
    args += ["--obs-mode", "privileged", "--set", "net_arch=[8]", "--set", "batch_size=8"]
    args += ["--set", "learning_starts=8", "--checkpoint-every", "1"]
    assert main(args) == 0
    line = capsys.readouterr().out
    assert "trained sac seed 0 on renal: 2 episodes, success" in line and str(out) in line
    assert "), last 2 " in line  # the trailing rate over the episodes there are
    saved = json.loads((out / "train-config.json").read_text())
    assert saved["net_arch"] == [8] and saved["env"]["obs_mode"] == "privileged"
    assert (out / "checkpoints" / "episode-00001.zip").is_file()

    assert main(["eval", "--checkpoint", str(out), "--episodes", "1", "--quiet"]) == 0
    assert "eval sac (trained on renal, seed 0) on renal: success" in capsys.readouterr().out
    assert (out / "eval" / "renal-seed2000000000" / "eval.mcap").is_file()

    # a recording made with the checkpoint names its algorithm; cathlog sim plays it too
    ckpt = str(out / "checkpoints" / "final.zip")
    rec = tmp_path / "rec"
    args = ["record", "--policy", ckpt, "--episodes", "1", "--out", str(rec)]
    assert main([*args, "--frame-every", "0"]) == 0
    run = read_info(rec / "run.mcap").metadata["run"]
    assert run["algorithm"] == "sac" and run["policy"] == ckpt
    assert main(["sim", "--policy", ckpt, "--episodes", "1"]) == 0
    assert "success rate" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["train", "--algo", "ppo"], "--algo 'ppo' is not a registered algorithm; choose one of"),
        (["train", "--algo", "sac-gail"], "needs the expert dataset: pass --expert-data DIR"),
        (["train", "--episodes", "0"], "--episodes must be in 1..100000"),
        (["train", "--set", "nope=1"], "--set 'nope=1': expected NAME=VALUE"),
        (["train", "--set", "pretrain=x"], "--set pretrain=... must be one of rlpd, bc, bc+rlpd"),
        (
            ["train", "--algo", "sac-gail", "--expert-data", "/no/such/dataset"],
            "--expert-data '/no/such/dataset': no such dataset folder",
        ),
        (["eval", "--checkpoint", "/no/such.zip"], "--checkpoint '/no/such.zip': no such file"),
        (["sim", "--policy", "/no/such.zip"], "no such checkpoint"),
    ],
)
def test_bad_input_is_one_clear_error(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_corrupt_checkpoint_given_to_eval_is_clear(tmp_path, capsys):
    bad = tmp_path / "final.zip"
    bad.write_bytes(b"PK\x03\x04 but not really a zip")
    assert main(["eval", "--checkpoint", str(bad)]) == 2
    assert "not a checkpoint" in capsys.readouterr().err


def test_mismatched_or_empty_expert_data_is_refused(expert):
    check_expert_data(expert)  # the real thing passes
    short = expert._replace(observations=expert.observations[:, :10], source="ds")
    with pytest.raises(ExpertDataError, match="--expert-data ds: observations have 10 values"):
        check_expert_data(short)
    with pytest.raises(ExpertDataError, match=r"observation names .* are not this env's"):
        check_expert_data(expert, names=("tip_x", "tip_y"))
    empty = expert._replace(**{k: getattr(expert, k)[:0] for k in ("observations", "actions")})
    with pytest.raises(ExpertDataError, match="no expert transitions"):
        check_expert_data(empty)
    bad = expert._replace(actions=np.full_like(expert.actions, np.nan))
    with pytest.raises(ExpertDataError, match="NaN"):
        check_expert_data(bad)


def test_config_round_trips_through_json_and_names_flags():
    from cathlog.train.config import apply_overrides, train_config_from_dict

    config = apply_overrides(TrainConfig(), ["net_arch=[32, 32]", "gail_reward_scale=2.5"])
    again = train_config_from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config and again.net_arch == (32, 32)
    with pytest.raises(ConfigError, match=r"--set batch_size=... must be > 0"):
        apply_overrides(config, ["batch_size=0"])
