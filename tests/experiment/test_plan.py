"""The plan: profiles, names, configs, the hash; flags refused with one error naming them."""

from __future__ import annotations

import json

import pytest

from cathlog.cli import main
from cathlog.errors import ConfigError, ExperimentError
from cathlog.experiment import build_plan, profile_config
from cathlog.experiment.folder import prepare_study
from cathlog.experiment.plan import read_plan
from cathlog.train import ALGORITHMS
from tests.experiment.conftest import tiny


def test_the_quick_profile_is_every_configuration_with_fewer_seeds_and_episodes():
    plan = build_plan(profile_config("quick"))
    trains = plan.of_kind("train")
    assert sorted({t.labels["algorithm"] for t in trains}) == sorted(ALGORITHMS)
    assert len(trains) == len(ALGORITHMS) * 2
    assert {t.config["episodes"] for t in trains} == {80}
    evals = plan.of_kind("eval")
    assert len(evals) == len(ALGORITHMS) * 2 * 3
    assert [t.id for t in plan.tasks[:2]] == ["expert", "dataset"]
    # the schedule is scaled to 80 episodes: warm-up and corrections from episode 13
    sac = plan.task("train/renal/sac-eil-gail/seed1").config
    assert sac["warmup_episodes"] == 13 and sac["correction_start"] == 13
    assert sac["schedule_k"] == pytest.approx(0.15)
    assert sac["expert_data"] == "dataset" and sac["out"] == "train/renal/sac-eil-gail/seed1"


def test_the_paper_profile_is_the_papers_protocol_with_ten_seeds():
    plan = build_plan(profile_config("paper"))
    trains, evals = plan.of_kind("train"), plan.of_kind("eval")
    assert len(trains) == len(ALGORITHMS) * 10
    assert {t.config["episodes"] for t in trains} == {300}
    assert {t.labels["seed"] for t in trains} == set(range(10))
    assert {t.labels["phantom"] for t in evals} == {"renal", "arch", "tortuous"}
    assert {t.config["episodes"] for t in evals} == {50} and len(evals) == len(ALGORITHMS) * 30
    # at 300 episodes the scaled schedule is the paper's (and cathlog train's defaults)
    c = trains[0].config
    assert (c["warmup_episodes"], c["correction_start"], c["schedule_k"]) == (50, 50, 0.04)
    # every evaluation waits for its own training run
    assert all(e.deps == (e.id.replace("eval/", "train/").rsplit("/", 1)[0],) for e in evals)


def test_the_demonstrations_observe_what_the_runs_observe(tmp_path):
    # GAIL's expert dataset is checked field by field against the env: an --env-set
    # observation must reach the expert recording too
    plan = build_plan(tiny(tmp_path, algos=("sac-gail",), env_set=("observation=route",)))
    assert plan.task("expert").config["observation"] == "route"
    assert plan.task("train/renal/sac-gail/seed0").config["env"]["observation"] == "route"
    assert build_plan(tiny(tmp_path, algos=("sac-gail",))).task("expert").config["observation"] == (
        "paper12"
    )


def test_every_folder_is_named_from_the_plan_and_the_hash_is_what_is_computed(tmp_path):
    a = build_plan(tiny(tmp_path, algos=("td3", "sac-gail"), seeds=2))
    ids = [t.id for t in a.tasks]
    assert ids[:2] == ["expert", "dataset"]
    assert "train/renal/td3/seed1" in ids and "eval/renal/sac-gail/seed0/arch" in ids
    assert len(set(ids)) == len(ids)
    # td3 needs no expert data; sac-gail waits for the dataset
    assert a.task("train/renal/td3/seed0").deps == ()
    assert a.task("train/renal/sac-gail/seed0").deps == ("dataset",)
    # how a study runs is not what it computes
    same = build_plan(tiny(tmp_path / "elsewhere", algos=("td3", "sac-gail"), seeds=2, workers=7))
    assert same.hash == a.hash
    other = build_plan(
        tiny(tmp_path, algos=("td3", "sac-gail"), seeds=2, train_set=("batch_size=8",))
    )
    assert other.hash != a.hash
    assert other.task("train/renal/td3/seed0").config["batch_size"] == 8
    # no expert and no dataset when no algorithm needs them
    assert [t.kind for t in build_plan(tiny(tmp_path, algos=("sac",))).tasks] == [
        "train",
        "eval",
        "eval",
    ]


@pytest.mark.parametrize(
    ("overrides", "flag"),
    [
        ({"algos": ("sac", "ppo")}, "--algos"),
        ({"seeds": 0}, "--seeds"),
        ({"episodes": 0}, "--episodes"),
        ({"eval_episodes": -1}, "--eval-episodes"),
        ({"backend": "slurm"}, "--backend"),
        ({"ray_address": "10.0.0.1:6379"}, "--ray-address"),
        ({"train_set": ("no_such_field=1",)}, "--set"),
        ({"train_set": ("batch_size=0",)}, "--set"),
        ({"env_set": ("no_such_field=1",)}, "--env-set"),
        ({"phantom": "no-such-phantom.json"}, "--phantom"),
        ({"expert_frames": "gif"}, "--expert-frames"),
        ({"eval_phantoms": ("renal", "nowhere.json")}, "--eval-phantoms"),
    ],
)
def test_a_wrong_setting_is_one_error_naming_its_flag(tmp_path, overrides, flag):
    with pytest.raises(ConfigError, match=flag):
        build_plan(tiny(tmp_path, **overrides))


def test_the_cli_refuses_a_wrong_flag_before_writing_anything(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["experiment", "--algos", "sac,nope", "--out", str(out)]) == 2
    assert "--algos: 'nope' is not a registered algorithm" in capsys.readouterr().err
    assert not out.exists()


def test_another_plan_in_the_same_folder_is_an_error_unless_overwrite(tmp_path):
    root = tmp_path / "study"
    root.mkdir()
    first = build_plan(tiny(root))
    assert prepare_study(root, first, overwrite=False) is False  # new
    assert prepare_study(root, first, overwrite=False) is True  # the same plan: resume
    (root / "train").mkdir()
    (root / "train" / "something").write_text("a run")
    (root / "notes.txt").write_text("mine")
    second = build_plan(tiny(root, episodes=5))
    with pytest.raises(ExperimentError, match=r"episodes: 4 in the folder, 5 now.*--overwrite"):
        prepare_study(root, second, overwrite=False)
    assert read_plan(root)[0].hash == first.hash  # untouched
    assert prepare_study(root, second, overwrite=True) is False
    assert read_plan(root)[1] == second.hash
    assert not (root / "train").exists()  # the old study's runs went
    assert (root / "notes.txt").read_text() == "mine"  # and nothing else did


def test_an_edited_plan_file_is_another_plan(tmp_path):
    root = tmp_path / "study"
    root.mkdir()
    plan = build_plan(tiny(root))
    prepare_study(root, plan, overwrite=False)
    data = json.loads((root / "plan.json").read_text())
    data["tasks"][0]["config"]["episodes"] = 99
    (root / "plan.json").write_text(json.dumps(data))
    with pytest.raises(ExperimentError, match=r"was edited or is damaged.*--overwrite"):
        prepare_study(root, plan, overwrite=False)
    assert prepare_study(root, plan, overwrite=True) is False
    assert read_plan(root)[0].hash == read_plan(root)[1] == plan.hash


def test_a_folder_that_is_not_a_study_is_never_touched(tmp_path, capsys):
    root = tmp_path / "recordings"
    root.mkdir()
    (root / "run.mcap").write_bytes(b"precious")
    args = ["experiment", "--algos", "sac", "--out", str(root), "--overwrite", "--quiet"]
    assert main(args) == 2
    assert "is not empty (run.mcap) and holds no plan.json" in capsys.readouterr().err
    assert (root / "run.mcap").read_bytes() == b"precious"
    assert sorted(p.name for p in root.iterdir()) == [".experiment.lock", "run.mcap"]


def test_a_phantom_file_is_planned_by_its_absolute_path(tmp_path, example_y_path, monkeypatch):
    monkeypatch.chdir(example_y_path.parent)
    plan = build_plan(tiny(tmp_path, phantom=example_y_path.name, eval_phantoms=("arch",)))
    train = plan.of_kind("train")[0]
    assert train.id == "train/example-y/sac/seed0"
    assert train.config["env"]["phantom"] == str(example_y_path.resolve())
    assert [t.labels["phantom"] for t in plan.of_kind("eval")] == [
        str(example_y_path.resolve()),
        "arch",
    ]


def test_views_hold_a_training_runs_last_episodes_and_eval_frames_are_checked(tmp_path):
    from cathlog.experiment.summary import _view_episodes

    config = tiny(tmp_path / "s", episodes=300, view_episodes=30)
    assert _view_episodes(config, "sac-seed0") == range(270, 300)
    assert _view_episodes(config, "expert") is None  # the demonstrations: every episode
    assert _view_episodes(tiny(tmp_path / "t", view_episodes=0), "sac-seed0") is None
    with pytest.raises(ConfigError, match="--eval-frames"):
        tiny(tmp_path / "u", eval_frames="gif")
    with pytest.raises(ConfigError, match="--view-episodes"):
        tiny(tmp_path / "v", view_episodes=-1)


def test_the_expert_choice_goes_to_the_eil_runs_only():
    plan = build_plan(profile_config("quick", expert="human:scripted"))
    experts = {t.labels["algorithm"]: t.config.get("expert") for t in plan.of_kind("train")}
    assert experts["sac-eil-gail"] == "human:scripted" and experts["sac-eil"] == "human:scripted"
    assert experts["sac"] == "oracle" and experts["td3"] == "oracle"  # the field's default
    with pytest.raises(ConfigError, match="--workers 1"):
        profile_config("quick", expert="human")
    with pytest.raises(ConfigError, match="--expert must be oracle"):
        profile_config("quick", expert="someone")
