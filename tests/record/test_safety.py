"""Refusals and failures: overwrite, unwritable places, a full disk, files that are not ours."""

from __future__ import annotations

import errno
import functools
import hashlib
import os
import resource
import signal
import subprocess

import pytest
from mcap.writer import Writer as McapWriter

from cathlog.errors import RecordingError
from cathlog.record import reader, sink
from cathlog.record import schema as s
from cathlog.record.recover import recover
from cathlog.record.writer import Recorder
from tests.record.conftest import record, write_episode


def test_existing_recording_is_refused_naming_the_flag(recording):
    before = hashlib.sha256(recording.read_bytes()).hexdigest()
    with pytest.raises(RecordingError, match=rf"{recording}.*--overwrite"):
        Recorder(recording)
    assert hashlib.sha256(recording.read_bytes()).hexdigest() == before


def test_overwrite_keeps_the_old_file_intact_until_close(recording):
    before = recording.read_bytes()
    rec = Recorder(recording, overwrite=True)
    write_episode(rec, 0)
    assert recording.read_bytes() == before  # still the old one while writing
    rec.close()
    assert reader.read_episodes(recording).episode.tolist() == [0]
    assert not list(recording.parent.glob(".*.partial"))


def test_overwrite_of_a_split_run_removes_stale_files(tmp_path):
    record(tmp_path / "run", episodes=4, episodes_per_file=1)
    with pytest.raises(RecordingError, match=r"run-00000.mcap.*--overwrite"):
        Recorder(tmp_path / "run", episodes_per_file=1)
    record(tmp_path / "run", episodes=2, episodes_per_file=1, overwrite=True)
    assert sorted(p.name for p in (tmp_path / "run").glob("*.mcap")) == [
        "run-00000.mcap",
        "run-00001.mcap",
    ]


def test_unwritable_place_names_the_path(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(RecordingError, match=r"cannot create recording .*a-file/run\.mcap"):
        Recorder(blocker / "run.mcap")


def test_a_folder_is_not_a_recording_path(tmp_path):
    with pytest.raises(RecordingError, match=r"is a folder.*episodes_per_file"):
        Recorder(tmp_path)


class _FullDisk:
    """A file that accepts the header, then fails like a full disk."""

    def __init__(self, inner, budget: int):
        self._inner, self._budget = inner, budget

    def write(self, data):
        self._budget -= len(data)
        if self._budget < 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return self._inner.write(data)

    def __getattr__(self, name):
        return getattr(self._inner, name)


def _fill_the_disk(rec: Recorder, path) -> None:
    with pytest.raises(RecordingError, match=rf"cannot write recording {path}: .*recover"):
        for e in range(20):
            write_episode(rec, e)
    with pytest.raises(RecordingError, match=r"recover"):  # and it stays failed
        rec.close()
    rec.close()  # a second close is quiet


def test_full_disk_is_a_recording_error_naming_the_file(tmp_path, monkeypatch):
    real_init = McapWriter.__init__

    def init(self, stream, *args, **kwargs):
        real_init(self, _FullDisk(stream, 20_000), *args, **kwargs)

    monkeypatch.setattr(sink, "McapWriter", type("W", (McapWriter,), {"__init__": init}))
    path = tmp_path / "full.mcap"
    _fill_the_disk(Recorder(path, background=False), path)


def test_write_error_in_the_writer_process_reaches_the_caller(tmp_path, monkeypatch):
    # the writer process starts with a 20 kB file size limit: its writes fail with EFBIG
    hard = resource.getrlimit(resource.RLIMIT_FSIZE)[1]

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, hard))

    popen = functools.partial(subprocess.Popen, preexec_fn=limited)
    monkeypatch.setattr(subprocess, "Popen", popen)
    path = tmp_path / "full.mcap"
    _fill_the_disk(Recorder(path), path)
    assert 0 < path.stat().st_size <= 20_000


def test_a_writer_process_that_dies_is_a_recording_error(tmp_path):
    path = tmp_path / "run.mcap"
    rec = Recorder(path)
    write_episode(rec, 0)
    write_episode(rec, 1)  # returns once episode 0 is in the file
    os.kill(rec._sink.pid, signal.SIGKILL)
    with pytest.raises(RecordingError, match=rf"writer process of recording {path} exited.*recov"):
        for e in range(1, 20):
            write_episode(rec, e)
    with pytest.raises(RecordingError, match=r"exited"):
        rec.close()
    assert recover(path).episodes_kept in (1, 2)


def test_close_twice_and_write_after_close(tmp_path):
    rec = Recorder(tmp_path / "a.mcap")
    rec.close()
    rec.close()
    with pytest.raises(RecordingError, match=r"closed"):
        rec.write_log(0.0, "late")


def test_unknown_compression_names_the_choices(tmp_path):
    with pytest.raises(RecordingError, match=r"'brotli'.*zstd.*--compression"):
        Recorder(tmp_path / "a.mcap", compression="brotli")


def test_not_mcap_file_gets_one_clear_error(tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("hello, this is text")
    with pytest.raises(RecordingError, match=rf"{bad} is not an MCAP file"):
        reader.read_steps(bad)


def test_empty_file_gets_one_clear_error(tmp_path):
    bad = tmp_path / "empty.mcap"
    bad.write_bytes(b"")
    with pytest.raises(RecordingError, match=r"not an MCAP file"):
        reader.read_episodes(bad)


def test_missing_file_names_it(tmp_path):
    with pytest.raises(RecordingError, match=r"cannot open recording .*nope.mcap"):
        reader.read_steps(tmp_path / "nope.mcap")


def test_foreign_mcap_and_unknown_schema_version(tmp_path):
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        w = McapWriter(f)
        w.start()
        w.finish()
    with pytest.raises(RecordingError, match=r"not a cathlog recording"):
        reader.read_steps(foreign)

    future = tmp_path / "future.mcap"
    with open(future, "wb") as f:
        w = McapWriter(f)
        w.start()
        w.add_metadata(s.META_RECORDING, {s.KEY_SCHEMA_VERSION: "cathlog.record/99"})
        w.finish()
    with pytest.raises(RecordingError, match=r"'cathlog.record/99'.*reads 'cathlog.record/1'"):
        reader.read_episodes(future)
