"""Crafted recordings: a damaged chunk is one error naming the file and its byte range, recover
drops it with the episodes it held; a phantom path in a recording's config is never opened."""

from __future__ import annotations

import pytest
from mcap.reader import make_reader

from cathlog.cli import main
from cathlog.errors import RecordingError, ReplayError
from cathlog.record import reader
from cathlog.record.recover import recover
from cathlog.record.writer import Recorder
from cathlog.replay.load import open_source, source_phantom
from tests.record.conftest import record, write_episode
from tests.untrusted.craft import text, y_phantom


@pytest.fixture
def recording(tmp_path):
    phantom = tmp_path / "y.json"
    phantom.write_text(text(y_phantom()))
    return record(tmp_path / "run.mcap", episodes=3, phantom=phantom)


def _chunks(path):
    with open(path, "rb") as f:
        return list(make_reader(f).get_summary().chunk_indexes)


def _damage(path, index, n=4096):
    """Flip ``n`` bytes in the middle of the data of chunk ``index``; its byte range."""
    chunk = _chunks(path)[index]
    raw = bytearray(path.read_bytes())
    start = (
        chunk.chunk_start_offset + chunk.chunk_length // 2 - min(n, chunk.chunk_length // 4) // 2
    )
    for i in range(start, start + min(n, chunk.chunk_length // 4)):
        raw[i] ^= 0xFF
    path.write_bytes(bytes(raw))
    return chunk.chunk_start_offset, chunk.chunk_start_offset + chunk.chunk_length


def _chunk_of_episode(path, episode):
    """The index of a chunk that holds steps of ``episode`` (by its time range)."""
    steps = reader.read_steps(path)
    times = steps[steps["episode"] == episode]["log_time_ns"]
    for i, c in enumerate(_chunks(path)):
        if c.message_start_time <= times.max() and c.message_end_time >= times.min():
            return i
    raise AssertionError("no chunk for the episode")


def test_a_damaged_chunk_is_an_error_naming_the_file_and_the_byte_range(recording, capsys):
    clean = reader.read_steps(recording)
    start, end = _damage(recording, _chunk_of_episode(recording, 1))
    for read in (reader.read_steps, reader.read_episodes, reader.read_perception):
        with pytest.raises(reader.DamagedChunkError) as err:
            read(recording)
        assert str(recording) in str(err.value)
        assert f"the chunk at bytes {start}-{end} is damaged" in str(err.value)
        assert "cathlog recover" in str(err.value)
    with pytest.raises(RecordingError, match="is damaged"):
        list(reader.iter_frames(recording))
    assert len(clean) > 0
    assert main(["view", str(recording), "--out", str(recording.with_suffix(".rrd"))]) == 2
    assert f"bytes {start}-{end}" in capsys.readouterr().err


def test_recover_drops_the_damaged_chunk_and_counts_the_episodes_it_held(recording, tmp_path):
    episodes = sorted(reader.read_episodes(recording)["episode"])
    start, end = _damage(recording, _chunk_of_episode(recording, 1))
    report = recover(recording, tmp_path / "fixed.mcap")
    assert report.damaged_chunks == (f"bytes {start}-{end}",)
    assert report.episodes_damaged >= 1
    assert report.episodes_kept + report.episodes_damaged == len(episodes)
    assert "damaged chunks" in str(report) and f"bytes {start}-{end}" in str(report)
    kept = sorted(reader.read_episodes(report.destination)["episode"])
    assert 1 not in kept and len(kept) == report.episodes_kept
    steps = reader.read_steps(report.destination)  # reads back whole, no damaged chunk left
    assert set(steps["episode"]) == set(kept)
    # each kept episode has every one of its steps
    original_steps = 0
    for e in kept:
        original_steps += int((steps["episode"] == e).sum())
    assert original_steps == len(steps)


def test_an_intact_recording_recovers_with_nothing_dropped(recording, tmp_path):
    report = recover(recording, tmp_path / "same.mcap")
    assert report.damaged_chunks == () and report.episodes_damaged == 0
    assert report.episodes_kept == 3


def test_a_recording_naming_dev_zero_as_its_phantom_is_refused_without_opening_it(tmp_path, capsys):
    path = tmp_path / "zero.mcap"
    with Recorder(path, config={"env": {"phantom": "/dev/zero"}}, seed=1) as rec:
        write_episode(rec, 0)
    source = open_source(path)
    with pytest.raises(ReplayError, match=r"names the phantom file '/dev/zero'; cathlog does not"):
        source_phantom(source)
    out = tmp_path / "replayed"
    assert main(["replay", str(path), "--out", str(out)]) == 2
    assert "does not open paths named inside a recording" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_recordings_must_be_regular_files(tmp_path):
    for target in ("/dev/zero", str(tmp_path)):
        with pytest.raises(RecordingError, match="not a regular file"):
            reader.read_info(target)


def test_deep_config_metadata_is_a_clear_error(tmp_path):
    path = tmp_path / "deep.mcap"
    deep: object = 1
    for _ in range(200):
        deep = [deep]
    with Recorder(path, config={"deep": deep}, seed=1) as rec:
        write_episode(rec, 0)
    with pytest.raises(RecordingError, match=r"metadata config: JSON nesting: depth 201 exceeds"):
        reader.read_info(path)
