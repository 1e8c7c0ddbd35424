"""What a crash can take: by default nothing that ``end_episode`` returned from; with ``fast``,
the episode handed over last if the writer process dies."""

from __future__ import annotations

import os
import shutil
import signal

import pytest

from cathlog.errors import RecordingError
from cathlog.record import reader
from cathlog.record.recover import recover
from cathlog.record.writer import Recorder
from tests.record.conftest import write_episode


def test_each_end_episode_returns_with_its_episode_in_the_file(tmp_path):
    path = tmp_path / "run.mcap"
    with Recorder(path) as rec:
        for e in range(3):
            write_episode(rec, e)
            # the file as a crash would leave it, right after end_episode returned
            copy = tmp_path / f"after-{e}.mcap"
            shutil.copyfile(path, copy)
            report = recover(copy, tmp_path / f"after-{e}.recovered.mcap")
            assert (report.episodes_kept, report.episodes_dropped) == (e + 1, 0)
    assert reader.read_episodes(path).episode.tolist() == [0, 1, 2]


def test_a_writer_process_killed_after_end_episode_keeps_every_ended_episode(tmp_path):
    path = tmp_path / "run.mcap"
    rec = Recorder(path)
    write_episode(rec, 0)
    write_episode(rec, 1)
    os.kill(rec._sink.pid, signal.SIGKILL)
    with pytest.raises(RecordingError, match=rf"writer process of recording {path} exited"):
        for e in range(2, 20):
            write_episode(rec, e)
    with pytest.raises(RecordingError):
        rec.close()
    report = recover(path)
    assert report.episodes_kept == 2
    assert reader.read_episodes(report.destination).episode.tolist() == [0, 1]


def test_fast_returns_before_the_episode_is_written_and_a_dead_writer_loses_it(tmp_path):
    path = tmp_path / "run.mcap"
    rec = Recorder(path, fast=True)
    write_episode(rec, 0)
    write_episode(rec, 1)
    rec._sink.wait()  # episodes 0 and 1 are in the file
    pid = rec._sink.pid
    os.kill(pid, signal.SIGSTOP)  # the writer process writes nothing from here on
    try:
        write_episode(rec, 2)  # fast: end_episode returns, episode 2 only handed over
    finally:
        os.kill(pid, signal.SIGKILL)
    with pytest.raises(RecordingError, match="exited"):
        rec.close()
    assert recover(path).episodes_kept == 2  # episode 2 was lost with the writer
