"""Which recordings count as runs: replay outputs copy their source's episodes and are left out."""

from __future__ import annotations

import pytest

from cathlog.analysis import load_runs
from cathlog.analysis.synthetic import write_run
from cathlog.errors import RecordingError


def test_replay_outputs_are_not_counted_twice(tmp_path):
    write_run(tmp_path / "sac-0" / "run.mcap", "sac", 0, episodes=5)
    write_run(tmp_path / "sac-0" / "replay" / "replay.mcap", "sac", 0, episodes=5, kind="replay")
    runs = load_runs([tmp_path])
    assert [(r.kind, len(r.episodes)) for r in runs] == [("train", 5)]
    with pytest.raises(RecordingError, match="cathlog replay"):
        load_runs([tmp_path / "sac-0" / "replay"])
