"""`cathlog train --expert ...`: a person's input path driven by the scripted stand-in, and the
replay of recorded designations."""

from __future__ import annotations

import json

import pytest

from cathlog.errors import ConfigError
from cathlog.record.reader import read_corrections
from cathlog.train.run import train
from tests.train.conftest import tiny_config


def test_a_scripted_person_designates_every_correction_through_the_human_path(tmp_path):
    config = tiny_config(tmp_path, "sac-eil", expert="human:scripted")
    result = train(config)
    corrections = read_corrections(result.recording)
    assert len(corrections) > 0
    assert set(corrections["expert"]) == {"human"}
    assert set(corrections["designated_by"]) == {"scripted:nearest-oracle"}
    assert set(corrections["designation"]) == {"candidate"}
    for row in corrections.to_dict("records"):
        shown = row["candidates"]
        assert len(shown) == 6 and [c["number"] for c in shown] == [1, 2, 3, 4, 5, 6]
        picked = shown[row["candidate"] - 1]
        # the designated pose is the picked candidate's, and the loop went for it
        assert row["target.bend_offset_px"] == pytest.approx(picked["pose"]["bend_offset_px"])
        assert row["target.tip_x_px"] == pytest.approx(picked["pose"]["tip_px"][0])
        assert row["daughter"] == picked["daughter"]
        assert row["decision_wall_s"] == 0.0  # a script's time is not a person's
    saved = json.loads((result.out / "train-config.json").read_text())
    assert saved["expert"] == "human:scripted"


def test_the_same_seed_gives_the_same_human_scripted_recording(tmp_path):
    a = train(tiny_config(tmp_path / "a", "sac-eil", expert="human:scripted", episodes=4))
    b = train(tiny_config(tmp_path / "b", "sac-eil", expert="human:scripted", episodes=4))
    ca, cb = read_corrections(a.recording), read_corrections(b.recording)
    cols = ["episode", "step", "target.bend_offset_px", "candidate", "final.tip_x_px"]
    assert len(ca) > 0
    assert ca[cols].equals(cb[cols])


@pytest.mark.parametrize("bad", ["person", "replay:", "Oracle"])
def test_a_bad_expert_names_the_flag_and_the_choices(tmp_path, bad):
    with pytest.raises(ConfigError, match="--expert must be oracle, human, human:scripted"):
        tiny_config(tmp_path, "sac-eil", expert=bad)
