"""`cathlog train --expert ...`: a person's input path driven by the scripted stand-in, and the
replay of recorded designations."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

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


def test_replay_plays_a_recorded_persons_designations_where_the_situation_matches(tmp_path):
    person = train(tiny_config(tmp_path / "person", "sac-eil", expert="human:scripted"))
    recorded = read_corrections(person.recording)
    replay = train(tiny_config(tmp_path / "replay", "sac-eil", expert=f"replay:{person.out}"))
    played = read_corrections(replay.recording)
    counts = json.loads((replay.out / "summary.json").read_text())["expert"]["replay"]
    matched = played[played["designated_by"].str.startswith("replay:")]
    # the same seed and algorithm: the first junction is the same situation, so its
    # designation comes back as the person made it
    assert counts.get("matched", 0) == len(matched) >= 1
    first, again = recorded.iloc[0], played.iloc[0]
    assert again["designated_by"] == "replay:scripted:nearest-oracle"
    for key in ("bifurcation", "target.bend_offset_px", "target.tip_x_px", "daughter"):
        assert again[key] == first[key]
    # every other correction is the oracle's, counted by why
    fallback = played[~played["designated_by"].str.startswith("replay:")]
    assert set(fallback["designated_by"]) <= {"oracle"}
    assert sum(v for k, v in counts.items() if k != "matched") == len(fallback)


def test_replay_falls_back_to_the_oracle_in_another_anatomy(tmp_path, example_y_path):
    person = train(tiny_config(tmp_path / "person", "sac-eil", expert="human:scripted"))
    other = tiny_config(tmp_path / "other", "sac-eil", expert=f"replay:{person.out}")
    other = dataclasses.replace(
        other, env=dataclasses.replace(other.env, phantom=str(example_y_path))
    )
    result = train(other)
    counts = json.loads((result.out / "summary.json").read_text())["expert"]["replay"]
    played = read_corrections(result.recording)
    assert len(played) > 0 and set(played["designated_by"]) == {"oracle"}
    assert counts == {"other anatomy": len(played)}


def test_replay_of_a_recording_without_corrections_is_refused(tmp_path):
    plain = train(tiny_config(tmp_path / "plain", "sac", episodes=2))
    with pytest.raises(ConfigError, match="holds no expert corrections"):
        train(tiny_config(tmp_path / "r", "sac-eil", expert=f"replay:{plain.out}", episodes=2))


def test_a_person_trains_from_the_terminal_with_a_view_per_junction(tmp_path, monkeypatch):
    """`--expert human` reads the person's answers from stdin (here a pipe: one line each,
    candidate 4 every time) and points every prompt at the junction's annotated view."""
    import io
    import sys

    monkeypatch.setattr(sys, "stdin", io.StringIO("4\n" * 200))
    result = train(tiny_config(tmp_path, "sac-eil", expert="human", episodes=4))
    corrections = read_corrections(result.recording)
    assert len(corrections) > 0
    assert set(corrections["designated_by"]) == {"person"}
    assert set(corrections["candidate"]) == {4}
    assert (corrections["decision_wall_s"] > 0).all()
    for view in corrections["view"]:
        assert view.endswith("_view.png") and (result.out / "human").exists()
        assert Path(view).is_file()
