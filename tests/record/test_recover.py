"""Cut a recording mid-episode, read it (an error pointing at recover), recover it."""

from __future__ import annotations

import hashlib

import pytest

from cathlog.errors import RecordingError
from cathlog.record import reader
from cathlog.record.recover import default_destination, recover
from cathlog.record.writer import Recorder
from tests.record.conftest import STEPS, write_episode


def _crashed(path, complete: int):
    """``complete`` finished episodes, then one in flight; returns the size after each end."""
    ends = []
    rec = Recorder(path, seed=1, background=False, chunk_size=4096)
    for e in range(complete):
        write_episode(rec, e)
        ends.append(path.stat().st_size)
    write_episode(rec, complete, end=False)  # small chunks: some of it reached the file
    rec.abort()
    return ends


def test_truncated_file_error_suggests_recover_and_recover_keeps_complete_episodes(tmp_path):
    src = tmp_path / "run.mcap"
    ends = _crashed(src, complete=3)
    cut = src.with_name("cut.mcap")
    cut.write_bytes(src.read_bytes()[: ends[1] + (ends[2] - ends[1]) // 2])  # mid-episode 2
    with pytest.raises(RecordingError, match=rf"cathlog recover {cut}"):
        reader.read_steps(cut)
    before = hashlib.sha256(cut.read_bytes()).hexdigest()

    report = recover(cut)
    assert report.destination == default_destination(cut) == tmp_path / "cut.recovered.mcap"
    assert (report.episodes_kept, report.episodes_dropped) == (2, 1)
    assert report.cut  # it says why reading stopped
    assert hashlib.sha256(cut.read_bytes()).hexdigest() == before  # source untouched
    episodes = reader.read_episodes(report.destination)
    assert episodes.episode.tolist() == [0, 1]
    steps = reader.read_steps(report.destination)
    assert sorted(set(steps.episode)) == [0, 1] and len(steps) == 2 * STEPS
    assert len(list(reader.iter_frames(report.destination, episode=1))) == STEPS + 1
    info = reader.read_info(report.destination)
    assert info.metadata["cathlog"]["seed"] == "1"
    assert info.metadata["cathlog.recovery"]["source"] == "cut.mcap"


def test_recover_of_a_crash_drops_only_the_episode_in_flight(tmp_path):
    src = tmp_path / "run.mcap"
    _crashed(src, complete=2)
    report = recover(src, tmp_path / "out.mcap")
    assert (report.episodes_kept, report.episodes_dropped) == (2, 1)
    assert report.messages_dropped > 0
    assert reader.read_episodes(tmp_path / "out.mcap").episode.tolist() == [0, 1]


def test_recover_of_a_complete_file_keeps_everything(recording, tmp_path):
    report = recover(recording, tmp_path / "copy.mcap")
    assert (report.episodes_kept, report.episodes_dropped, report.cut) == (3, 0, "")
    a, b = reader.read_steps(recording), reader.read_steps(tmp_path / "copy.mcap")
    assert a.drop(columns="file").equals(b.drop(columns="file"))


def test_recover_refuses_to_overwrite_or_to_write_over_its_source(recording, tmp_path):
    with pytest.raises(RecordingError, match=r"is the source"):
        recover(recording, recording, overwrite=True)
    other = tmp_path / "other.mcap"
    other.write_bytes(b"x")
    with pytest.raises(RecordingError, match=r"already exists.*--overwrite"):
        recover(recording, other)


def test_recover_of_a_non_mcap_file(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_text("nope")
    with pytest.raises(RecordingError, match=r"not an MCAP file"):
        recover(bad)


def test_recover_verb_prints_the_report(tmp_path, capsys):
    import argparse

    from cathlog.commands import recover as recover_cli

    src = tmp_path / "run.mcap"
    _crashed(src, complete=1)
    parser = argparse.ArgumentParser()
    recover_cli.add_arguments(parser)
    assert recover_cli.main(parser.parse_args([str(src), "-o", str(tmp_path / "ok.mcap")])) == 0
    assert "kept 1 complete episodes" in capsys.readouterr().out
    assert reader.read_episodes(tmp_path / "ok.mcap").episode.tolist() == [0]
