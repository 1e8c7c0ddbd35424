"""--mode correction: a FuzzyConfig's commands on the recorded errors against the recorded ones."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cathlog.control.correction import CORRECTION_RULES
from cathlog.errors import ConfigError, ReplayError
from cathlog.record import reader
from cathlog.replay import correction as C
from cathlog.replay import load


def test_the_recorded_controller_reproduces_every_command(expert_recording):
    source = load.open_source(expert_recording)
    config = C.recorded_fuzzy_config(source)
    assert config.rules == CORRECTION_RULES  # the loop's decoupled table, from the config
    results = C.replay_correction(source, [0, 1])
    diffs = [d for r in results for d in r.diffs]
    assert len(diffs) == len(reader.read_fuzzy(expert_recording)) > 0
    assert not any(d.differs for d in diffs)
    assert max(abs(d.rotation_diff_deg) for d in diffs) <= C.DEFAULT_TOLERANCE
    assert max(d.membership_diff for d in diffs) < 1e-12
    # the commands compared are the controller's, not zero: both signs of rotation occur
    rotations = np.array([d.recorded_rotation_deg for d in diffs])
    assert (np.abs(rotations) > 1.0).any()


def test_other_output_sets_change_the_rotation_commands_only(expert_recording, tmp_path):
    source = load.open_source(expert_recording)
    file = tmp_path / "fuzzy.json"
    file.write_text(json.dumps({"out_rot_centers_deg": [-40, -20, 0, 20, 40]}))
    config = C.fuzzy_config_file(file, C.recorded_fuzzy_config(source))
    assert config.out_rot_centers_deg == (-40.0, -20.0, 0.0, 20.0, 40.0)
    assert config.rules == CORRECTION_RULES  # the rest stays the recording's
    results = C.replay_correction(source, [0, 1], config=config)
    diffs = [d for r in results for d in r.diffs]
    assert any(d.differs for d in diffs)
    assert max(abs(d.translation_diff_mm) for d in diffs) <= C.DEFAULT_TOLERANCE
    moved = [d for d in diffs if abs(d.recorded_rotation_deg) > 1.0]
    # output sets moved outwards: every rotation command grows, its sign kept
    ratios = [d.rotation_deg / d.recorded_rotation_deg for d in moved]
    assert moved and 1.2 < min(ratios) and max(ratios) < 1.5
    d = next(r for r in results if r.verdict == "differs").tally.reported
    assert "rotation_deg" in d.field


def test_the_default_rule_table_holds_the_push_while_misoriented(expert_recording, tmp_path):
    source = load.open_source(expert_recording)
    file = tmp_path / "fuzzy.json"
    file.write_text(json.dumps({"rules": "default"}))
    config = C.fuzzy_config_file(file, C.recorded_fuzzy_config(source))
    diffs = [d for r in C.replay_correction(source, [0, 1], config=config) for d in r.diffs]
    misoriented = [d for d in diffs if abs(d.e_rot_deg) >= 60 and abs(d.e_trans_mm) >= 20]
    assert all(abs(d.translation_mm) < 1e-9 for d in misoriented)
    assert any(abs(d.translation_diff_mm) > 0.1 for d in diffs)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        ('{"rules": "mine"}', "not a built-in table"),
        ('{"trans_half_width": 1.0}', "does not know"),
        ('{"trans_centers_cm": [2, 1, 0, -1, -2]}', "strictly increasing"),
    ],
)
def test_a_bad_fuzzy_config_file_gets_one_clear_error(expert_recording, tmp_path, text, match):
    file = tmp_path / "fuzzy.json"
    file.write_text(text)
    base = C.recorded_fuzzy_config(load.open_source(expert_recording))
    with pytest.raises(ConfigError, match=match):
        C.fuzzy_config_file(file, base)


def test_a_recording_without_corrections_is_refused(heuristic_recording):
    with pytest.raises(ReplayError, match=r"no fuzzy iterations.*--policy expert"):
        C.replay_correction(load.open_source(heuristic_recording), [0])
