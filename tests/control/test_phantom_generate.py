"""cathlog phantom generate: solvable phantoms only, the same files for the same seeds, the
rejections counted; the solvability rule; the expert on a new anatomy every episode."""

import json

import numpy as np
import pytest

from cathlog import constants as K
from cathlog.cli import main
from cathlog.control import make_demonstrator
from cathlog.control.phantom_generate import GenerateConfig, generate_phantoms
from cathlog.control.rollout import run_episode
from cathlog.control.solvable import SolvableConfig, Verdict, check_solvable
from cathlog.errors import ConfigError
from cathlog.sim.catalog import load_phantom
from cathlog.sim.env import BifurcationNavEnv
from cathlog.sim.families import generate


def test_generate_writes_the_family_seeds_files_and_a_report(tmp_path):
    out = tmp_path / "renal"
    assert (
        main(
            [
                "phantom",
                "generate",
                "--family",
                "renal",
                "--seed",
                "3",
                "--count",
                "2",
                "--out",
                str(out),
                "--check-episodes",
                "1",
                "--no-sheet",
            ]
        )
        == 0
    )
    report = json.loads((out / "generate-report.json").read_text())
    kept = [r for r in report["seeds"] if r["solved"]]
    assert len(kept) == 2 and report["totals"]["accepted"] == 2
    assert [r["seed"] for r in report["seeds"]][:1] == [3]
    for r in kept:  # the file is the env's anatomy of that seed, byte for byte
        assert (out / r["file"]).read_text() == generate("renal", r["seed"]).text
        load_phantom(out / r["file"])
    assert json.loads((out / "generate-config.json").read_text())["count"] == 2
    # never overwrites what is there unless asked
    assert main(["phantom", "generate", "--family", "renal", "--out", str(out)]) == 2


def test_unsolvable_seeds_are_rejected_and_counted(tmp_path, monkeypatch):
    import cathlog.control.solvable as solvable

    def verdict(phantom, config=None):  # the expert fails on the odd seeds
        ok = phantom.name.endswith(("0", "2", "4", "6", "8"))
        return Verdict(ok, int(ok), 1, () if ok else ("seed 0: max_steps in aorta",), 0.0)

    monkeypatch.setattr(solvable, "check_solvable", verdict)
    report = generate_phantoms(
        GenerateConfig(family="bifurcation", out=str(tmp_path), seed=1, count=2, sheet=False),
        progress=False,
    )
    assert [r["seed"] for r in report["seeds"]] == [1, 2, 3, 4]
    assert [r["seed"] for r in report["seeds"] if r["solved"]] == [2, 4]
    assert report["totals"]["expert_rejected"] == 2
    assert sorted(p.name for p in tmp_path.glob("bifurcation-*.json")) == [
        "bifurcation-000002.json",
        "bifurcation-000004.json",
    ]


def test_a_family_that_yields_too_few_is_one_error(tmp_path, monkeypatch):
    import cathlog.control.solvable as solvable

    monkeypatch.setattr(
        solvable, "check_solvable", lambda p, c=None: Verdict(False, 0, 1, ("x",), 0.0)
    )
    config = GenerateConfig(family="arch", out=str(tmp_path), count=1, max_seeds=2, sheet=False)
    with pytest.raises(ConfigError, match="raise --max-seeds"):
        generate_phantoms(config, progress=False)


@pytest.mark.parametrize(
    "kwargs, flag",
    [({"family": "liver"}, "--family"), ({"count": 0}, "--count"), ({"check": "x"}, "--check")],
)
def test_bad_generate_flags_name_the_flag(kwargs, flag, tmp_path):
    with pytest.raises(ConfigError, match=flag):
        GenerateConfig(**{"family": "renal", "out": str(tmp_path), **kwargs})


def test_the_solvability_rule_runs_the_demonstrator():
    v = check_solvable(generate("renal", 0).phantom, SolvableConfig(episodes=1))
    assert v.solved and v.successes == 1 and v.failures == ()


def test_the_expert_steers_a_new_anatomy_each_episode():
    env = BifurcationNavEnv(phantom="family:renal")
    wrapped, policy = make_demonstrator(env)
    names, entries = [], []
    for seed in (11, 12):
        r = run_episode(wrapped, policy, 0, seed)
        assert r.success, r
        names.append(env.phantom.name)
        entries.append(wrapped.loop.pose_source.entry_px)  # follows the anatomy's entry
    assert names == ["renal-11", "renal-12"]
    for name, entry in zip(names, entries, strict=True):
        p = generate("renal", int(name.split("-")[1])).phantom
        np.testing.assert_allclose(entry, env.camera.to_px(p.entry_point))


def test_contact_sheet_is_written(tmp_path):
    import cv2

    generate_phantoms(
        GenerateConfig(family="arch", out=str(tmp_path), count=2, check="geometry"),
        progress=False,
    )
    sheet = cv2.imread(str(tmp_path / "sheet.png"))
    assert sheet is not None and sheet.shape == (360, 4 * 480, 3)
    assert K.INFO_PHANTOM == "phantom"
